//! Colour science: the embedded CIE 1931 2° observer, XYZ → CIELAB → CIEDE2000, and XYZ →
//! linear sRGB.

use crate::table::Table;

/// The CIE 1931 2° colour matching functions, 360–830 nm at 1 nm (colour-science 0.4 tables).
pub const CMF_CSV: &str = include_str!("../data/cie1931_2deg_cmf.csv");

/// The embedded CMF table, columns `xbar, ybar, zbar`.
pub fn cmf_table() -> Table {
    Table::parse(CMF_CSV).expect("the embedded CMF table parses")
}

/// The embedded CIE illuminants, by name: `D65`, `A`, `FL2`, `FL11`, `LED_B3`.
pub fn embedded_illuminant(name: &str) -> Option<Table> {
    let csv = match name.to_ascii_uppercase().replace('-', "_").as_str() {
        "D65" => include_str!("../data/illuminant_D65.csv"),
        "A" => include_str!("../data/illuminant_A.csv"),
        "FL2" => include_str!("../data/illuminant_FL2.csv"),
        "FL11" => include_str!("../data/illuminant_FL11.csv"),
        "LED_B3" => include_str!("../data/illuminant_LED_B3.csv"),
        _ => return None,
    };
    Some(Table::parse(csv).expect("the embedded illuminant tables parse"))
}

/// The names [`embedded_illuminant`] knows, in report order.
pub const EMBEDDED_ILLUMINANTS: [&str; 5] = ["D65", "A", "FL2", "FL11", "LED_B3"];

/// CIE XYZ → CIELAB relative to the white `white` (CIE 15: `L* = 116 f(Y/Yn) − 16`, ...).
pub fn xyz_to_lab(xyz: [f64; 3], white: [f64; 3]) -> [f64; 3] {
    let f = |t: f64| {
        const D: f64 = 6.0 / 29.0;
        if t > D * D * D { t.cbrt() } else { t / (3.0 * D * D) + 4.0 / 29.0 }
    };
    let (fx, fy, fz) = (f(xyz[0] / white[0]), f(xyz[1] / white[1]), f(xyz[2] / white[2]));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// The CIEDE2000 colour difference ΔE₀₀ of two CIELAB colours (CIE 142-2001, with the
/// implementation notes of Sharma, Wu and Dalal 2005; kL = kC = kH = 1).
pub fn ciede2000(lab1: [f64; 3], lab2: [f64; 3]) -> f64 {
    use std::f64::consts::PI;
    let deg = PI / 180.0;
    let [l1, a1, b1] = lab1;
    let [l2, a2, b2] = lab2;
    let c_bar = 0.5 * (a1.hypot(b1) + a2.hypot(b2));
    let g = 0.5 * (1.0 - (c_bar.powi(7) / (c_bar.powi(7) + 25f64.powi(7))).sqrt());
    let (a1p, a2p) = ((1.0 + g) * a1, (1.0 + g) * a2);
    let (c1p, c2p) = (a1p.hypot(b1), a2p.hypot(b2));
    let hue = |b: f64, a: f64| {
        if a == 0.0 && b == 0.0 {
            0.0
        } else {
            let h = b.atan2(a) / deg;
            if h < 0.0 { h + 360.0 } else { h }
        }
    };
    let (h1p, h2p) = (hue(b1, a1p), hue(b2, a2p));
    let dl = l2 - l1;
    let dc = c2p - c1p;
    let dh = if c1p * c2p == 0.0 {
        0.0
    } else if (h2p - h1p).abs() <= 180.0 {
        h2p - h1p
    } else if h2p - h1p > 180.0 {
        h2p - h1p - 360.0
    } else {
        h2p - h1p + 360.0
    };
    let dh_big = 2.0 * (c1p * c2p).sqrt() * (0.5 * dh * deg).sin();
    let l_bar = 0.5 * (l1 + l2);
    let c_bar_p = 0.5 * (c1p + c2p);
    let h_bar = if c1p * c2p == 0.0 {
        h1p + h2p
    } else if (h1p - h2p).abs() <= 180.0 {
        0.5 * (h1p + h2p)
    } else if h1p + h2p < 360.0 {
        0.5 * (h1p + h2p + 360.0)
    } else {
        0.5 * (h1p + h2p - 360.0)
    };
    let t = 1.0 - 0.17 * ((h_bar - 30.0) * deg).cos()
        + 0.24 * ((2.0 * h_bar) * deg).cos()
        + 0.32 * ((3.0 * h_bar + 6.0) * deg).cos()
        - 0.20 * ((4.0 * h_bar - 63.0) * deg).cos();
    let d_theta = 30.0 * (-((h_bar - 275.0) / 25.0).powi(2)).exp();
    let rc = 2.0 * (c_bar_p.powi(7) / (c_bar_p.powi(7) + 25f64.powi(7))).sqrt();
    let sl = 1.0 + 0.015 * (l_bar - 50.0).powi(2) / (20.0 + (l_bar - 50.0).powi(2)).sqrt();
    let sc = 1.0 + 0.045 * c_bar_p;
    let sh = 1.0 + 0.015 * c_bar_p * t;
    let rt = -(2.0 * d_theta * deg).sin() * rc;
    let (x, y, z) = (dl / sl, dc / sc, dh_big / sh);
    (x * x + y * y + z * z + rt * y * z).sqrt()
}

/// CIE XYZ → linear sRGB (IEC 61966-2-1 primaries, D65 white; no chromatic adaptation).
pub fn xyz_to_linear_srgb(xyz: [f64; 3]) -> [f64; 3] {
    const M: [[f64; 3]; 3] =
        [[3.2404542, -1.5371385, -0.4985314], [-0.9692660, 1.8760108, 0.0415560], [0.0556434, -0.2040259, 1.0572252]];
    M.map(|row| row[0] * xyz[0] + row[1] * xyz[1] + row[2] * xyz[2])
}

/// ΔE₀₀ between two XYZ colours seen under the same white.
pub fn delta_e_xyz(xyz1: [f64; 3], xyz2: [f64; 3], white: [f64; 3]) -> f64 {
    ciede2000(xyz_to_lab(xyz1, white), xyz_to_lab(xyz2, white))
}
