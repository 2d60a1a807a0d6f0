//! The path tracer: next-event estimation with multiple importance sampling (power heuristic),
//! Russian roulette, and a maximum depth, over diffuse surfaces and black emitters.
//!
//! Directions are cosine-sampled (`pdf = cos θ / π`, so the diffuse `f cos θ / pdf` is the
//! operator `K` alone), lights are chosen uniformly among the area lights and the environment,
//! a point of an area light uniformly by area, and an environment direction uniformly on the
//! sphere. Every weight here is wavelength-free, and Russian roulette keeps a path with its
//! material's fixed survival probability, so the geometric path — drawn from `geometry` — is
//! the same under every estimator; the spectral part goes to [`PathSpectrum`].
//!
//! Depth counts surface vertices: depth 1 is direct light only. A path that leaves vertex
//! `max_depth` still collects (with its MIS weight) the emitter its last direction hits.

use super::estimator::PathSpectrum;
use super::material::Emission;
use super::scene::{Scene, Surface};
use gilo_core::Result;
use gilo_core::synthetic::Rng;
use gilo_scene::rays::PreparedRay;
use gilo_scene::sampling::{cosine_hemisphere, uniform_sphere};
use glam::DVec3;
use std::f64::consts::PI;

/// Russian roulette starts after this many vertices.
pub const ROULETTE_DEPTH: usize = 2;

/// The power heuristic `a² / (a² + b²)`.
fn power_heuristic(a: f64, b: f64) -> f64 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

fn ray(origin: DVec3, dir: DVec3, t_max: f64) -> Result<PreparedRay> {
    PreparedRay::new(origin.as_vec3().to_array(), dir.as_vec3().to_array(), 0.0, t_max as f32)
}

/// A light sample seen from a point: the emission, the direction and distance to it, and the
/// solid-angle density of having drawn it (light choice included).
struct LightSample<'s> {
    emission: &'s Emission,
    dir: DVec3,
    distance: f64,
    pdf: f64,
}

impl Scene {
    /// The point `[b0, b1, b2]` of triangle `t`.
    fn point_on(&self, t: u32, b: [f64; 3]) -> DVec3 {
        let [a, bb, c] = self.rays.mesh().triangle(t as usize).map(|p| p.as_dvec3());
        a * b[0] + bb * b[1] + c * b[2]
    }

    /// The solid-angle density of drawing the point `y` of light `l` (facing `n_l`) from `x`.
    fn area_light_pdf(&self, l: usize, x: DVec3, y: DVec3, n_l: DVec3) -> f64 {
        let d = y - x;
        let dist2 = d.length_squared();
        let cos_l = n_l.dot(-d / dist2.sqrt());
        if cos_l <= 0.0 {
            return 0.0;
        }
        dist2 / (cos_l * self.lights[l].area() * self.light_count() as f64)
    }

    /// The solid-angle density of drawing an environment direction.
    fn environment_pdf(&self) -> f64 {
        1.0 / (4.0 * PI * self.light_count() as f64)
    }

    /// Draws a light and a direction towards it from `x`.
    fn sample_light(&self, x: DVec3, rng: &mut Rng) -> Option<LightSample<'_>> {
        let count = self.light_count();
        let k = rng.below(count);
        let u = [rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0)];
        if k == self.lights.len() {
            let d = uniform_sphere(u[0], u[1]);
            let emission = self.environment.as_ref().expect("k counts the environment");
            return Some(LightSample {
                emission,
                dir: DVec3::from(d),
                distance: f64::INFINITY,
                pdf: self.environment_pdf(),
            });
        }
        let light = &self.lights[k];
        let pick = u[0] * light.area();
        let i = light.cumulative.partition_point(|&c| c <= pick).min(light.triangles.len() - 1);
        let t = light.triangles[i];
        let s = u[1].sqrt();
        let y = self.point_on(t, [1.0 - s, u[2] * s, s * (1.0 - u[2])]);
        let d = y - x;
        let distance = d.length();
        let pdf = self.area_light_pdf(k, x, y, self.normals[t as usize]);
        (pdf > 0.0 && distance > 0.0).then(|| LightSample {
            emission: &light.emission,
            dir: d / distance,
            distance,
            pdf,
        })
    }

    /// True when nothing blocks `x + t·dir` for `t < distance` (minus the offsets).
    fn visible(&self, x: DVec3, dir: DVec3, distance: f64) -> Result<bool> {
        let t_max = if distance.is_finite() { distance - 2.0 * self.epsilon } else { f64::MAX };
        Ok(t_max > 0.0 && !self.rays.occluded(&ray(x, dir, t_max)?))
    }
}

/// The XYZ carried by one camera path through the image point `(px, py)`.
pub fn trace<'a>(
    scene: &'a Scene,
    spectrum: &mut dyn PathSpectrum<'a>,
    geometry: &mut Rng,
    wavelengths: &mut Rng,
    (px, py): (f64, f64),
    max_depth: usize,
) -> Result<[f64; 3]> {
    let (w, h) = scene.size;
    let mut origin = DVec3::from(scene.camera.eye.map(f64::from));
    let mut dir = DVec3::from(scene.camera.ray_direction_at(px as f32, py as f32, w, h).map(f64::from));
    spectrum.begin(wavelengths);
    let mut total = [0.0; 3];
    let mut add = |weight: f64, xyz: [f64; 3]| (0..3).for_each(|c| total[c] += weight * xyz[c]);
    // The throughput's wavelength-free part (Russian roulette) and the BSDF density of the last
    // direction (None for the camera ray: no MIS).
    let (mut beta, mut bsdf_pdf) = (1.0, None::<f64>);
    for depth in 1.. {
        let Some(hit) = scene.rays.closest_hit(&ray(origin, dir, f64::MAX)?) else {
            if let Some(env) = &scene.environment {
                let weight = bsdf_pdf.map_or(1.0, |p| power_heuristic(p, scene.environment_pdf()));
                add(beta * weight, spectrum.connect(env, wavelengths)?);
            }
            break;
        };
        let x = origin + dir * hit.t as f64;
        let mut n = scene.normals[hit.triangle as usize];
        match scene.surfaces[hit.triangle as usize] {
            Surface::Light(l) => {
                let l = l as usize;
                let light_pdf = scene.area_light_pdf(l, origin, x, n);
                if light_pdf > 0.0 {
                    let weight = bsdf_pdf.map_or(1.0, |p| power_heuristic(p, light_pdf));
                    add(beta * weight, spectrum.connect(&scene.lights[l].emission, wavelengths)?);
                }
                break;
            }
            Surface::Material(m) => {
                if depth > max_depth {
                    break;
                }
                let material = &scene.materials[m as usize];
                if !spectrum.push(material, wavelengths)? {
                    break;
                }
                if n.dot(dir) > 0.0 {
                    n = -n;
                }
                let x = x + n * scene.epsilon;
                if let Some(s) = scene.sample_light(x, geometry) {
                    let cos = n.dot(s.dir);
                    if cos > 0.0 && scene.visible(x, s.dir, s.distance)? {
                        let bsdf = cos / PI;
                        let weight = power_heuristic(s.pdf, bsdf) * bsdf / s.pdf;
                        add(beta * weight, spectrum.connect(s.emission, wavelengths)?);
                    }
                }
                if depth >= ROULETTE_DEPTH && depth < max_depth {
                    if geometry.uniform(0.0, 1.0) >= material.survival {
                        break;
                    }
                    beta /= material.survival;
                }
                let d = DVec3::from(cosine_hemisphere(
                    n.to_array(),
                    geometry.uniform(0.0, 1.0),
                    geometry.uniform(0.0, 1.0),
                ));
                let cos = n.dot(d);
                if cos <= 0.0 {
                    break;
                }
                (origin, dir, bsdf_pdf) = (x, d, Some(cos / PI));
            }
        }
    }
    Ok(total)
}
