//! `recoil fetch-sample`: downloads the CMU sample (the BVH files `../shared/mocap/cmu/` holds,
//! listed with origin, path, commit, size and md5 in `config/cmu-sample.toml`, taken from its
//! SOURCES.md) into `DIR/cmu/{walk,run,jump}/`, so `recoil serve --mocap-dir DIR` works on a
//! machine without the shared captures.
//!
//! Each file goes to `NAME.part` first and becomes `NAME` only once its md5 matches: a file
//! whose checksum differs is refused (deleted, named in the error). An interrupted run leaves
//! its `.part` files; the next run asks for the rest with an HTTP `Range` request. Files already
//! present with the right checksum are not fetched again.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, bail};
use md5::{Digest, Md5};
use serde::Deserialize;

/// The sample list, compiled in (a fresh machine has no shared/ to read it from).
const SAMPLE: &str = include_str!("../../config/cmu-sample.toml");

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder to put the sample in (files land in DIR/cmu/...; `serve` looks in ./data).
    #[arg(long, default_value = "data")]
    pub to: PathBuf,
    /// Fetch from a mirror laid out like shared/mocap/cmu (URL/walk/02_01.bvh, ...) instead of
    /// the origin repository at its pinned commit.
    #[arg(long)]
    pub base_url: Option<String>,
}

/// `config/cmu-sample.toml`.
#[derive(Debug, Deserialize)]
pub struct Sample {
    pub repository: String,
    pub commit: String,
    /// Raw-file address of the repository at `commit`.
    pub origin: String,
    pub file: Vec<SampleFile>,
}

/// One file of the sample.
#[derive(Debug, Deserialize)]
pub struct SampleFile {
    /// Path under `cmu/` (e.g. `walk/02_01.bvh`).
    pub path: String,
    /// Path in the origin repository.
    pub origin_path: String,
    /// Bytes.
    pub size: u64,
    pub md5: String,
}

/// The compiled-in sample list.
pub fn sample() -> Sample {
    toml::from_str(SAMPLE).expect("config/cmu-sample.toml parses")
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let sample = sample();
    let dir = args.to.join("cmu");
    fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let total: u64 = sample.file.iter().map(|f| f.size).sum();
    eprintln!(
        "recoil: fetching {} CMU files ({:.1} MB) from {} into {}",
        sample.file.len(),
        total as f64 / 1e6,
        args.base_url
            .clone()
            .unwrap_or_else(|| format!("{} @ {}", sample.repository, sample.commit)),
        dir.display()
    );
    let bar = indicatif::ProgressBar::new(total).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {bytes}/{total_bytes} {bytes_per_sec} {msg}",
        )
        .expect("a valid template"),
    );
    let agent = ureq::Agent::new_with_defaults();
    let (mut refused, mut failed, mut fetched) = (Vec::new(), Vec::new(), 0);
    for f in &sample.file {
        bar.set_message(f.path.clone());
        let url = match &args.base_url {
            Some(b) => format!("{}/{}", b.trim_end_matches('/'), f.path),
            None => format!("{}/{}", sample.origin, f.origin_path),
        };
        match fetch(&agent, &url, &dir.join(&f.path), f, &bar) {
            Ok(Outcome::Present) => {}
            Ok(Outcome::Fetched) => fetched += 1,
            Err(Failure::Checksum(why)) => refused.push(format!("{}: {why}", f.path)),
            Err(Failure::Other(e)) => failed.push(format!("{}: {e:#}", f.path)),
        }
    }
    bar.finish_and_clear();
    report(&sample, &dir, fetched, &refused, &failed)
}

fn report(
    sample: &Sample,
    dir: &Path,
    fetched: usize,
    refused: &[String],
    failed: &[String],
) -> anyhow::Result<ExitCode> {
    let ok = sample.file.len() - refused.len() - failed.len();
    eprintln!(
        "recoil: {ok}/{} files verified in {} ({fetched} fetched now)",
        sample.file.len(),
        dir.display()
    );
    let mut problems = Vec::new();
    if !refused.is_empty() {
        problems.push(format!(
            "refused {} file(s) whose md5 does not match the sample list (deleted):\n  {}",
            refused.len(),
            refused.join("\n  ")
        ));
    }
    if !failed.is_empty() {
        problems.push(format!(
            "{} file(s) not fetched; run the command again to resume:\n  {}",
            failed.len(),
            failed.join("\n  ")
        ));
    }
    if !problems.is_empty() {
        bail!("{}", problems.join("\n"));
    }
    eprintln!(
        "recoil: done. Serve it with `recoil serve --mocap-dir {}` (CMU data: \
         mocap.cs.cmu.edu, created with funding from NSF EIA-0196217)",
        dir.parent().unwrap_or(dir).display()
    );
    Ok(ExitCode::SUCCESS)
}

enum Outcome {
    Present,
    Fetched,
}

enum Failure {
    /// The whole file arrived but its md5 is not the listed one.
    Checksum(String),
    Other(anyhow::Error),
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Other(e)
    }
}

/// Makes `dest` the verified file `f`, downloading (or resuming) from `url` when needed.
fn fetch(
    agent: &ureq::Agent,
    url: &str,
    dest: &Path,
    f: &SampleFile,
    bar: &indicatif::ProgressBar,
) -> Result<Outcome, Failure> {
    if dest.exists() && md5_of(dest)? == f.md5 {
        bar.inc(f.size);
        return Ok(Outcome::Present);
    }
    if let Some(p) = dest.parent() {
        fs::create_dir_all(p).with_context(|| format!("creating {}", p.display()))?;
    }
    let part = PathBuf::from(format!("{}.part", dest.display()));
    download(agent, url, &part, f.size, bar)?;
    let got = md5_of(&part)?;
    if got != f.md5 {
        let _ = fs::remove_file(&part);
        return Err(Failure::Checksum(format!("md5 {got}, expected {}", f.md5)));
    }
    fs::rename(&part, dest).with_context(|| format!("renaming {}", part.display()))?;
    Ok(Outcome::Fetched)
}

/// Brings `part` to `size` bytes from `url`, asking only for the bytes it lacks.
fn download(
    agent: &ureq::Agent,
    url: &str,
    part: &Path,
    size: u64,
    bar: &indicatif::ProgressBar,
) -> anyhow::Result<()> {
    let mut have = fs::metadata(part).map(|m| m.len()).unwrap_or(0);
    if have > size {
        fs::remove_file(part)?;
        have = 0;
    }
    bar.inc(have);
    if have == size {
        return Ok(());
    }
    let mut req = agent.get(url);
    if have > 0 {
        req = req.header("Range", format!("bytes={have}-"));
    }
    let resp = req.call().with_context(|| format!("GET {url}"))?;
    let status = resp.status().as_u16();
    let mut out = match status {
        206 => OpenOptions::new().append(true).open(part)?,
        200 => {
            // The server sent the whole file (no ranges): start over.
            bar.set_position(bar.position().saturating_sub(have));
            have = 0;
            File::create(part)?
        }
        s => bail!("GET {url}: HTTP {s}"),
    };
    let mut body = resp.into_body().into_reader();
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let n = match body.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) => {
                out.flush()?;
                bail!("interrupted after {have} of {size} bytes ({e}); the part is kept");
            }
        };
        out.write_all(&buf[..n])?;
        have += n as u64;
        bar.inc(n as u64);
    }
    out.flush()?;
    if have != size {
        bail!("got {have} of {size} bytes; the part is kept");
    }
    Ok(())
}

/// Hex md5 of a file.
fn md5_of(path: &Path) -> anyhow::Result<String> {
    let mut file = File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut h = Md5::new();
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex::encode(h.finalize()))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_sample_list_names_thirty_files_with_checksums() {
        let s = super::sample();
        assert_eq!(s.file.len(), 30);
        assert!(s.origin.contains(&s.commit));
        for f in &s.file {
            assert_eq!(f.md5.len(), 32, "{f:?}");
            assert!(f.size > 100_000, "{f:?}");
            assert!(
                f.origin_path.ends_with(f.path.rsplit('/').next().unwrap()),
                "{f:?}"
            );
        }
    }
}
