//! Writes the `.fmu` archive (FMI 2.0 §2.3, FMI 3.0 §2.5): `modelDescription.xml` at the root,
//! `binaries/linux64/<modelIdentifier>.so` (FMI 2.0) or `binaries/x86_64-linux/...` (FMI 3.0),
//! `resources/` and `documentation/index.html`. Both archives ship the same library.
//! Deflate only, no Zip64, forward slashes, fixed timestamps (reproducible archives).

use super::model_description;
use super::variables::{DEFAULT_SCENE, MODEL_IDENTIFIER, PLUMBING_SCENE};
use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Where the archive's pieces come from.
pub struct PackageInputs {
    /// The release cdylib (`target/release/librkdms.so`).
    pub library: PathBuf,
    /// The default scene stored as `resources/double_pendulum.json`.
    pub scene: PathBuf,
    /// The plumbing scene stored as `resources/plumbing_pendulum.json`.
    pub plumbing_scene: PathBuf,
    /// `documentation/index.html`.
    pub documentation: PathBuf,
    /// Ship the library as built (with its debug information) instead of stripped.
    pub keep_debug: bool,
    /// FMI version of the archive: 2 (the default) or 3.
    pub fmi_version: u8,
}

impl PackageInputs {
    /// The project's defaults relative to the repository root: the shell scene
    /// `scenes/double_pendulum.json` and the plumbing scene `fmu/resources/plumbing_pendulum.json`.
    pub fn from_repo(root: &Path) -> PackageInputs {
        PackageInputs {
            library: root.join("target/release/librkdms.so"),
            scene: root.join("scenes").join(DEFAULT_SCENE),
            plumbing_scene: root.join("fmu/resources").join(PLUMBING_SCENE),
            documentation: root.join("fmu/documentation/index.html"),
            keep_debug: false,
            fmi_version: 2,
        }
    }
}

fn read(p: &Path) -> Result<Vec<u8>> {
    std::fs::read(p).map_err(|e| Error::Io {
        path: p.display().to_string(),
        msg: e.to_string(),
    })
}

/// The library as shipped: stripped of debug information and of symbols not needed for
/// dynamic linking (`strip --strip-unneeded`, binutils; the 34 exported FMI functions stay).
/// The release build keeps its debug information for profiling; the FMU does not need it
/// (about 47 MB against 5 MB).
pub fn shipped_library(library: &Path, keep_debug: bool) -> Result<Vec<u8>> {
    if keep_debug {
        return read(library);
    }
    read(library)?; // a missing library is reported as such, not as a strip failure
    let tmp = std::env::temp_dir().join(format!(
        "rkdms-fmu-{}-{}.so",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    ));
    let run = std::process::Command::new("strip")
        .arg("--strip-unneeded")
        .arg("-o")
        .arg(&tmp)
        .arg(library)
        .output();
    let result = match run {
        Err(e) => Err(Error::Io {
            path: library.display().to_string(),
            msg: format!(
                "cannot run `strip` to remove the debug information ({e}): install binutils, or pass --keep-debug to ship the library unstripped"
            ),
        }),
        Ok(o) if !o.status.success() => Err(Error::Io {
            path: library.display().to_string(),
            msg: format!(
                "`strip --strip-unneeded` failed ({}): {}",
                o.status,
                String::from_utf8_lossy(&o.stderr).trim()
            ),
        }),
        Ok(_) => read(&tmp),
    };
    let _ = std::fs::remove_file(&tmp);
    result
}

/// Writes the archive to `out`; returns the list of entry names.
pub fn write_fmu(inputs: &PackageInputs, out: &Path) -> Result<Vec<String>> {
    let defaults = super::model::scene_defaults(&inputs.scene)?;
    let (xml, platform) = match inputs.fmi_version {
        2 => (model_description::xml(&defaults, None), "linux64"),
        3 => (model_description::xml3(&defaults, None), "x86_64-linux"),
        v => {
            return Err(Error::Input(format!(
                "FMI version {v}: this FMU is built for FMI 2 or 3"
            )));
        }
    };
    let entries: Vec<(String, Vec<u8>, u32)> = vec![
        (
            "modelDescription.xml".into(),
            xml.map_err(|e| Error::Input(format!("{}: {e}", inputs.scene.display())))?
                .into_bytes(),
            0o644,
        ),
        (
            format!("binaries/{platform}/{MODEL_IDENTIFIER}.so"),
            shipped_library(&inputs.library, inputs.keep_debug)?,
            0o755,
        ),
        (
            format!("resources/{DEFAULT_SCENE}"),
            read(&inputs.scene)?,
            0o644,
        ),
        (
            format!("resources/{PLUMBING_SCENE}"),
            read(&inputs.plumbing_scene)?,
            0o644,
        ),
        (
            "documentation/index.html".into(),
            read(&inputs.documentation)?,
            0o644,
        ),
    ];
    let io = |e: std::io::Error| Error::Io {
        path: out.display().to_string(),
        msg: e.to_string(),
    };
    let zerr = |e: zip::result::ZipError| Error::Io {
        path: out.display().to_string(),
        msg: e.to_string(),
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let file = std::fs::File::create(out).map_err(io)?;
    let mut z = zip::ZipWriter::new(file);
    for (name, data, mode) in &entries {
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .last_modified_time(zip::DateTime::default())
            .unix_permissions(*mode);
        z.start_file(name.as_str(), opts).map_err(zerr)?;
        z.write_all(data).map_err(io)?;
    }
    z.finish().map_err(zerr)?;
    Ok(entries.into_iter().map(|e| e.0).collect())
}
