//! The mutation test of every file loader (issue 10): seeded truncations, bit flips and byte
//! insertions of one real file per loader. Every mutant must give a clean error that names the
//! file, or a valid result, and never a panic, a hang or an allocation out of proportion to the
//! file.
//!
//! # Cases
//! A case applies one mutation (3 cases in 4) or a mix of 2 or 3 in turn, each one of:
//! a truncation to a random length; 1–8 random bit flips; an insertion of 1–16 random bytes at
//! a random offset. Half the offsets are uniform over the whole file and half over its first
//! 4 KiB, where the headers that declare sizes and counts live. Case `i` of loader `L` draws
//! from its own [`Rng`] seeded by `(seed, L, i)`, so one case replays on its own.
//!
//! # Checks
//! * A panic (caught with `catch_unwind`, also from threads the loader joins) fails the case.
//! * A result is judged by the loader's entry in [`LOADERS`]: values finite where the type
//!   promises it, shapes consistent. An error must be located in the mutated file.
//! * Allocation: a counting global allocator tracks the peak of live heap bytes during each
//!   case, over what was live before it; the bound is [`allocation_bound`].
//! * Time: a watchdog thread ends the process, naming the case, when one runs longer than the
//!   limit (a running thread cannot be stopped, so a hang cannot become an ordinary failure).
//!
//! # Environment
//! * `GILO_MUTATIONS`: cases per loader (default 2000, under a minute in `--release` on a
//!   busy 2-core machine; the figure, 10⁴, takes about three minutes).
//! * `GILO_MUTATION_SEED`: the seed (default: a fixed one, so that every run, CI included, tests
//!   the same mutants; set it to explore others). It is printed with the count.
//! * `GILO_MUTATION_ONLY`: comma-separated loader names to run (default: all).
//! * `GILO_MUTATION_CASE`: run only this case index (to replay a failure), and keep its mutant
//!   (the path is printed).
//! * `GILO_MUTATION_TIMEOUT_S`: the per-case time limit in seconds (default 5).
//!
//! Summaries go straight to stderr, past the test harness's capture, so the seed shows in
//! every run.

use gilo::core::GiloError;
use gilo::core::hybrid::HybridOperator;
use gilo::core::io::{read_hybrid, read_mixture, write_hybrid};
use gilo::core::synthetic::{Rng, spectral_bench_case};
use gilo::core::{Mixture, Result};
use gilo_image::Image;
use gilo_poisson::{Domain, ReferenceVolume};
use gilo_scene::Mesh;
use gilo_spectral::bispectral::Bispectral;
use gilo_spectral::table::Table;
use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
use std::sync::{Mutex, MutexGuard, Once, PoisonError};
use std::time::{Duration, Instant};

// Only `kitchen` is used here (the module allows its own unused items).
#[path = "../crates/gilo-scene/tests/common/mod.rs"]
mod scene_data;

// ---------------------------------------------------------------------------------------------
// Allocation accounting

/// The global allocator of this test binary: [`System`], counting live bytes and their peak,
/// and refusing any allocation that would take the live bytes past [`HARD_CAP`].
struct Counting;

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Heap bytes live now.
static LIVE: AtomicUsize = AtomicUsize::new(0);
/// The highest [`LIVE`] since the last [`begin_case`].
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// Live bytes beyond which allocations are refused (no limit outside a case).
static HARD_LIMIT: AtomicUsize = AtomicUsize::new(usize::MAX);

/// The safety net above what was live before a case: an allocation past it is refused, so a
/// loader that believes a header claiming gigabytes fails this test instead of exhausting the
/// machine (the refusal aborts the process, after [`refused`] names the case).
const HARD_CAP: usize = 2 << 30;

impl Counting {
    /// Counts `grow` more live bytes, or refuses them (false) when they would pass the limit.
    fn reserve(grow: usize) -> bool {
        let live = LIVE.fetch_add(grow, Relaxed).saturating_add(grow);
        if live > HARD_LIMIT.load(Relaxed) {
            LIVE.fetch_sub(grow, Relaxed);
            refused(live);
            return false;
        }
        PEAK.fetch_max(live, Relaxed);
        true
    }

    /// Allocates with `alloc`, counting the bytes.
    fn counted(layout: Layout, alloc: impl FnOnce() -> *mut u8) -> *mut u8 {
        if !Self::reserve(layout.size()) {
            return std::ptr::null_mut();
        }
        let p = alloc();
        if p.is_null() {
            LIVE.fetch_sub(layout.size(), Relaxed);
        }
        p
    }
}

// SAFETY: every call forwards to `System` with the caller's arguments; the counters only observe.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        Self::counted(layout, || unsafe { System.alloc(layout) })
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        Self::counted(layout, || unsafe { System.alloc_zeroed(layout) })
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let old = layout.size();
        if new_size > old && !Self::reserve(new_size - old) {
            return std::ptr::null_mut();
        }
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        match (p.is_null(), new_size > old) {
            (true, true) => LIVE.fetch_sub(new_size - old, Relaxed),
            (false, false) => LIVE.fetch_sub(old - new_size, Relaxed),
            _ => 0,
        };
        p
    }
}

/// Reports a refused allocation (without allocating: the allocator is the caller), and lifts the
/// limit so that the abort that follows can print its backtrace. The refused size counts in the
/// case's peak, in case the loader handles the refusal.
fn refused(live: usize) {
    HARD_LIMIT.store(usize::MAX, Relaxed);
    PEAK.fetch_max(live, Relaxed);
    let mut err = std::io::stderr();
    let _ = match CURRENT.try_lock().as_deref() {
        Ok(Some((case, _))) => {
            writeln!(err, "mutation test: {case}: refused an allocation taking live bytes to {live}")
        }
        _ => writeln!(err, "mutation test: refused an allocation taking live bytes to {live}"),
    };
}

/// The allocation bound of a case: `BOUND_FACTOR × max(mutant's size, the original's peak) +
/// BOUND_SLACK` bytes of peak live heap over what was live before the case.
///
/// The original's peak (measured by loading the unmutated file, after a warm-up load) is what
/// this file's content legitimately costs: decoded samples of a compressed image or mesh,
/// parsed structures, the reader's buffers. A mutant changes that content by a few bytes, so
/// a valid decode of it costs about the same, while a header that claims more content than the
/// bytes hold must be refused before anything of the claimed size is allocated. The factor
/// leaves room for vectors that grow by doubling (2×) and for a different but legitimate path
/// through the loader; the slack covers fixed-size buffers and tables that dominate small files.
fn allocation_bound(file_len: usize, original_peak: usize) -> usize {
    const BOUND_FACTOR: usize = 4;
    const BOUND_SLACK: usize = 4 << 20;
    BOUND_FACTOR * file_len.max(original_peak) + BOUND_SLACK
}

// ---------------------------------------------------------------------------------------------
// The case in progress, the watchdog and the panic hook

/// The case in progress (its description and start), for the watchdog, the panic hook and
/// [`refused`]; `None` between cases.
static CURRENT: Mutex<Option<(String, Instant)>> = Mutex::new(None);
/// The message of the last panic inside a case.
static PANIC: Mutex<Option<String>> = Mutex::new(None);

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Installs, once, the panic hook (quiet inside a case, recording the message; the default
/// outside) and the watchdog thread that ends the process when a case exceeds `limit`.
fn install_hooks(limit: Duration) {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if lock(&CURRENT).is_some() {
                *lock(&PANIC) = Some(info.to_string());
            } else {
                default(info);
            }
        }));
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_millis(50));
                if let Some((case, start)) = &*lock(&CURRENT)
                    && start.elapsed() > limit
                {
                    let _ = writeln!(std::io::stderr(), "mutation test: {case}: still running after {limit:?}, a hang");
                    std::process::exit(1);
                }
            }
        });
    });
}

/// Peak live bytes over the baseline, and the elapsed time, of one call of `f` under the case
/// description `case`; a panic becomes `Err(message)`.
fn measured<T>(case: String, f: impl FnOnce() -> T) -> (std::result::Result<T, String>, usize, Duration) {
    let baseline = LIVE.load(Relaxed);
    let start = Instant::now();
    *lock(&CURRENT) = Some((case, start));
    PEAK.store(baseline, Relaxed);
    HARD_LIMIT.store(baseline.saturating_add(HARD_CAP), Relaxed);
    let result = catch_unwind(AssertUnwindSafe(f));
    HARD_LIMIT.store(usize::MAX, Relaxed);
    let peak = PEAK.load(Relaxed).saturating_sub(baseline);
    let elapsed = start.elapsed();
    *lock(&CURRENT) = None;
    let result = result.map_err(|_| lock(&PANIC).take().unwrap_or_else(|| "a panic".into()));
    (result, peak, elapsed)
}

// ---------------------------------------------------------------------------------------------
// Mutations

/// An offset in `0..n`: uniform over the file half the time, over its first 4 KiB otherwise.
fn offset(rng: &mut Rng, n: usize) -> usize {
    if rng.below(2) == 0 { rng.below(n) } else { rng.below(n.min(4096)) }
}

/// Applies one random mutation to `bytes` and describes it.
fn mutate_once(rng: &mut Rng, bytes: &mut Vec<u8>) -> String {
    let n = bytes.len();
    match rng.below(3) {
        0 => {
            let len = offset(rng, n);
            bytes.truncate(len);
            format!("truncate to {len} bytes")
        }
        1 if n > 0 => {
            let flips: Vec<String> = (0..1 + rng.below(8))
                .map(|_| {
                    let (at, bit) = (offset(rng, n), rng.below(8));
                    bytes[at] ^= 1 << bit;
                    format!("{at}.{bit}")
                })
                .collect();
            format!("flip bits (byte.bit) {}", flips.join(" "))
        }
        _ => {
            let at = offset(rng, n + 1);
            let new: Vec<u8> = (0..1 + rng.below(16)).map(|_| rng.next_u64() as u8).collect();
            let hex: String = new.iter().map(|b| format!("{b:02x}")).collect();
            bytes.splice(at..at, new);
            format!("insert {hex} at {at}")
        }
    }
}

/// Case `index` of loader `name`: the mutated bytes and a description of the mutations.
fn mutant(seed: u64, name: &str, index: usize, original: &[u8]) -> (Vec<u8>, String) {
    let name_hash =
        name.bytes().fold(0xCBF2_9CE4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01B3));
    let mut rng = Rng::new(Rng::new(seed ^ name_hash ^ (index as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)).next_u64());
    let mut bytes = original.to_vec();
    let steps = if rng.below(4) == 0 { 2 + rng.below(2) } else { 1 };
    let what: Vec<String> = (0..steps).map(|_| mutate_once(&mut rng, &mut bytes)).collect();
    (bytes, what.join(", then "))
}

// ---------------------------------------------------------------------------------------------
// The loaders

/// What a loader made of a file.
enum Outcome {
    /// A result that passed the loader's validity check.
    Valid,
    /// A clean error, located in the file.
    Rejected,
    /// A result that fails the validity check, or an error that does not name the file.
    Invalid(String),
}

/// Judges a loader's result: `check` for a value; an error must be located in `path`.
fn judge<T>(path: &Path, read: Result<T>, check: impl FnOnce(&T) -> std::result::Result<(), String>) -> Outcome {
    match read {
        Ok(value) => check(&value).map_or_else(Outcome::Invalid, |()| Outcome::Valid),
        Err(GiloError::InFile { path: p, .. }) if p == path => Outcome::Rejected,
        Err(e) => Outcome::Invalid(format!("the error does not name the file: {e}")),
    }
}

/// A loader under test.
struct Loader {
    /// Its name in reports and in `GILO_MUTATION_ONLY`.
    name: &'static str,
    /// The real file it mutates: a shipped or shared file, or one written by the project's own
    /// writer (from real data where there is some) into the folder given. `None`, with a
    /// message, when the data it comes from is absent.
    original: fn(&Path) -> Option<PathBuf>,
    /// Reads a file and judges the result.
    load: fn(&Path) -> Outcome,
}

/// Every loader, with its file.
const LOADERS: &[Loader] = &[
    Loader {
        name: "mixture-json",
        original: |_| Some(repo_file("crates/gilo-cli/data/demo_kernel.json")),
        load: |p| judge(p, read_mixture(p), check_mixture),
    },
    Loader {
        name: "mixture-safetensors",
        original: |_| Some(repo_file("crates/gilo-cli/data/poisson_disk_kernel.safetensors")),
        load: |p| judge(p, read_mixture(p), check_mixture),
    },
    Loader {
        name: "hybrid-json",
        original: |dir| Some(written_hybrid(&dir.join("spectral.json"))),
        load: |p| judge(p, read_hybrid(p), check_hybrid),
    },
    Loader {
        name: "hybrid-safetensors",
        original: |dir| Some(written_hybrid(&dir.join("spectral.safetensors"))),
        load: |p| judge(p, read_hybrid(p), check_hybrid),
    },
    Loader {
        name: "exr",
        original: |_| shared_file("envmaps/studio.exr"),
        load: |p| judge(p, Image::read(p), check_image),
    },
    Loader {
        name: "png",
        original: |dir| {
            let path = dir.join("studio.png");
            Image::read(&shared_file("envmaps/studio.exr")?).and_then(|img| img.write(&path)).expect("write the PNG");
            Some(path)
        },
        load: |p| judge(p, Image::read(p), check_image),
    },
    Loader {
        name: "hdr",
        original: |dir| {
            let img = Image::read(&shared_file("envmaps/studio.exr")?).expect("read the EXR");
            let pixels: Vec<image::Rgb<f32>> =
                img.data.chunks_exact(3).map(|p| image::Rgb([p[0], p[1], p[2]])).collect();
            let mut bytes = Vec::new();
            image::codecs::hdr::HdrEncoder::new(&mut bytes)
                .encode(&pixels, img.width as usize, img.height as usize)
                .expect("encode the HDR");
            let path = dir.join("studio.hdr");
            std::fs::write(&path, bytes).expect("write the HDR");
            Some(path)
        },
        load: |p| judge(p, Image::read(p), check_image),
    },
    Loader {
        name: "obj",
        original: |_| shared_file("meshes/bunny_small.obj"),
        load: |p| judge(p, Mesh::read(p), check_mesh),
    },
    Loader { name: "obj-zst", original: |_| scene_data::kitchen(), load: |p| judge(p, Mesh::read(p), check_mesh) },
    Loader {
        name: "glb",
        original: |_| shared_file("meshes/BoxTextured.glb"),
        load: |p| judge(p, Mesh::read(p), check_mesh),
    },
    Loader {
        name: "domain-json",
        original: |dir| {
            let path = dir.join("star.json");
            std::fs::write(&path, Domain::builtin("star").expect("the star domain").to_json())
                .expect("write the domain");
            Some(path)
        },
        load: |p| judge(p, Domain::from_file(p), check_domain),
    },
    Loader {
        name: "bispectral-bfc",
        original: |_| Some(repo_file("crates/gilo-spectral/data/HERPIORA.BFC")),
        load: |p| judge(p, Bispectral::read(p), check_bispectral),
    },
    Loader {
        name: "bispectral-csv",
        original: |dir| {
            let m = Bispectral::read(&repo_file("crates/gilo-spectral/data/HERPIORA.BFC")).expect("read HERPIORA");
            let path = dir.join("HERPIORA.csv");
            std::fs::write(&path, m.to_csv()).expect("write the matrix CSV");
            Some(path)
        },
        load: |p| judge(p, Bispectral::read(p), check_bispectral),
    },
    Loader {
        name: "spectrum-csv",
        original: |_| Some(repo_file("crates/gilo-spectral/data/cie1931_2deg_cmf.csv")),
        load: |p| judge(p, Table::read(p), check_table),
    },
    Loader {
        name: "poisson-reference",
        original: |dir| {
            let path = dir.join("star.reference.safetensors");
            let star = Domain::builtin("star").expect("the star domain");
            gilo_poisson::reference::harmonic_measure(&star, 12, 10, 8, 16, 5)
                .and_then(|r| r.save(&path))
                .expect("write the reference");
            Some(path)
        },
        load: |p| judge(p, ReferenceVolume::load(p), check_reference),
    },
];

/// A file of this repository.
fn repo_file(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// A file of the shared data folder beside the checkout, if present.
fn shared_file(relative: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data").join(relative);
    if !p.exists() {
        eprintln!("{} is absent: skipping its loader", p.display());
        return None;
    }
    Some(p)
}

/// Writes the spectral benchmark's hybrid operator to `path` (JSON or safetensors by extension).
fn written_hybrid(path: &Path) -> PathBuf {
    let (off, diag, _) = spectral_bench_case(&mut Rng::new(7)).expect("the spectral case");
    write_hybrid(path, &HybridOperator::new(off, diag).expect("a valid operator")).expect("write the operator");
    path.to_path_buf()
}

type Check = std::result::Result<(), String>;

fn all_finite<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
    values.into_iter().all(|v| v.is_finite())
}

fn check_mixture(m: &Mixture) -> Check {
    m.validate().map_err(|e| e.to_string())
}

fn check_hybrid(op: &HybridOperator) -> Check {
    if op.off().dim() != 2 || op.off().out_dim() != Some(1) || op.diag().dim() != 1 {
        return Err("the parts have the wrong dimensions".into());
    }
    check_mixture(op.off()).and_then(|()| check_mixture(op.diag()))
}

fn check_image(img: &Image) -> Check {
    let samples = img.width as usize * img.height as usize * img.channels;
    if !(1..=4).contains(&img.channels) || img.data.len() != samples {
        return Err(format!("{}×{}×{} image with {} samples", img.width, img.height, img.channels, img.data.len()));
    }
    Ok(())
}

fn check_mesh(m: &Mesh) -> Check {
    m.validate().map_err(|e| e.to_string())
}

fn check_domain(d: &Domain) -> Check {
    let points = d.curves().iter().flat_map(|c| &c.points).flatten();
    if d.curves().is_empty() || !all_finite(points) || !(d.total_length().is_finite() && d.total_length() > 0.0) {
        return Err(format!("{} curves of total length {}", d.curves().len(), d.total_length()));
    }
    Ok(())
}

fn check_bispectral(m: &Bispectral) -> Check {
    let consistent = m.values.len() == m.emission.len() * m.excitation.len();
    if !consistent || !all_finite(m.values.iter().chain(&m.emission).chain(&m.excitation)) {
        return Err(format!("{}×{} matrix with {} values", m.emission.len(), m.excitation.len(), m.values.len()));
    }
    Ok(())
}

fn check_table(t: &Table) -> Check {
    let consistent = !t.columns.is_empty() && t.columns.iter().all(|c| c.len() == t.lambda.len());
    if !consistent
        || !all_finite(t.columns.iter().flatten().chain(&t.lambda))
        || t.lambda.windows(2).any(|w| w[1] <= w[0])
    {
        return Err(format!("table of {} wavelengths and {} columns", t.lambda.len(), t.columns.len()));
    }
    Ok(())
}

fn check_reference(r: &ReferenceVolume) -> Check {
    let pixels = r.width as usize * r.height as usize;
    let shapes = r.slices.len() == r.z_bins
        && r.mask.len() == pixels
        && r.slices.iter().all(|s| s.channels == 1 && s.data.len() == pixels);
    let finite = r.slices.iter().flat_map(|s| &s.data).chain(&r.mask).all(|v| v.is_finite());
    if !shapes || !finite {
        return Err(format!("{}×{}×{} reference with inconsistent or non-finite arrays", r.width, r.height, r.z_bins));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The test

fn env<T: std::str::FromStr>(key: &str) -> Option<T> {
    let v = std::env::var(key).ok()?;
    Some(v.parse().unwrap_or_else(|_| panic!("{key}={v} does not parse")))
}

/// What one loader's cases gave.
#[derive(Default)]
struct Tally {
    valid: usize,
    rejected: usize,
    failed: usize,
    time: Duration,
    slowest: Duration,
    /// The highest peak over the bound of its case.
    peak_of_bound: f64,
    /// The highest peak over the original file's size.
    peak_of_file: f64,
}

/// The seed of every run that sets none (CI's), so that a failure replays without being told.
const DEFAULT_SEED: u64 = 1_797_415_151_609_097_018;

#[test]
fn every_loader_survives_mutations() {
    let count: usize = env("GILO_MUTATIONS").unwrap_or(2000);
    let seed: u64 = env("GILO_MUTATION_SEED").unwrap_or(DEFAULT_SEED);
    let only: Option<String> = env("GILO_MUTATION_ONLY");
    let replay: Option<usize> = env("GILO_MUTATION_CASE");
    install_hooks(Duration::from_secs_f64(env("GILO_MUTATION_TIMEOUT_S").unwrap_or(5.0)));
    let mut err = std::io::stderr();
    let _ = writeln!(err, "mutation test: seed {seed}, {count} cases per loader (GILO_MUTATION_SEED, GILO_MUTATIONS)");

    // tmpfs where there is one: rewriting a file per case on a disk costs milliseconds.
    let shm = Path::new("/dev/shm");
    let base = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
    let dir = base.join(format!("gilo-mutation-{}", std::process::id()));
    let mutants = dir.join("mutant");
    std::fs::create_dir_all(&mutants).expect("create the temporary folder");
    let selected = LOADERS.iter().filter(|l| only.as_deref().is_none_or(|o| o.split(',').any(|n| n.trim() == l.name)));
    let mut failures = Vec::new();
    let mut cases = 0;
    for loader in selected {
        let Some(original_path) = (loader.original)(&dir) else { continue };
        let original = std::fs::read(&original_path).expect("read the original file");
        let target = mutants.join(original_path.file_name().expect("a file name"));
        // The original must load; the second load, after the warm-up (thread pools, lazy
        // statics), measures its peak.
        std::fs::write(&target, &original).expect("write the original");
        let mut original_peak = 0;
        for _ in 0..2 {
            let (outcome, peak, _) = measured(format!("{}: the original", loader.name), || (loader.load)(&target));
            assert!(
                matches!(outcome, Ok(Outcome::Valid)),
                "{}: the original {} does not load",
                loader.name,
                original_path.display()
            );
            original_peak = peak;
        }

        let mut tally = Tally::default();
        let wall = Instant::now();
        let indices = replay.map_or(0..count, |i| i..i + 1);
        for index in indices {
            let (bytes, what) = mutant(seed, loader.name, index, &original);
            std::fs::write(&target, &bytes).expect("write the mutant");
            let case = format!(
                "{} case {index} ({what}); replay with GILO_MUTATION_SEED={seed} GILO_MUTATION_ONLY={} \
                 GILO_MUTATION_CASE={index} cargo test --release --test mutation",
                loader.name, loader.name
            );
            let bound = allocation_bound(bytes.len(), original_peak);
            let (outcome, peak, elapsed) = measured(case.clone(), || (loader.load)(&target));
            let problem = match outcome {
                Err(panic) => Some(format!("panicked: {panic}")),
                Ok(Outcome::Invalid(why)) => Some(format!("invalid result: {why}")),
                _ if peak > bound => Some(format!("peak allocation {peak} bytes exceeds the bound {bound}")),
                Ok(Outcome::Valid) => {
                    tally.valid += 1;
                    None
                }
                Ok(Outcome::Rejected) => {
                    tally.rejected += 1;
                    None
                }
            };
            if let Some(problem) = problem {
                tally.failed += 1;
                failures.push(format!("{case}: {problem}"));
            }
            cases += 1;
            tally.time += elapsed;
            tally.slowest = tally.slowest.max(elapsed);
            tally.peak_of_bound = tally.peak_of_bound.max(peak as f64 / bound as f64);
            tally.peak_of_file = tally.peak_of_file.max(peak as f64 / original.len() as f64);
        }
        let _ = writeln!(
            err,
            "mutation test: {:<19} {} bytes: {} valid, {} rejected, {} failed; loads {:.1} s of {:.1} s, slowest \
             {:.0} ms; original peak {:.1}× the file, mutants' highest {:.1}× the file = {:.2} of the bound",
            loader.name,
            original.len(),
            tally.valid,
            tally.rejected,
            tally.failed,
            tally.time.as_secs_f64(),
            wall.elapsed().as_secs_f64(),
            tally.slowest.as_secs_f64() * 1e3,
            original_peak as f64 / original.len() as f64,
            tally.peak_of_file,
            tally.peak_of_bound,
        );
    }
    if replay.is_some() {
        let _ = writeln!(err, "mutation test: the mutants are kept in {}", mutants.display());
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(
        failures.is_empty(),
        "{} of {cases} mutants failed (seed {seed}):\n{}",
        failures.len(),
        failures.iter().take(20).cloned().collect::<Vec<_>>().join("\n")
    );
}
