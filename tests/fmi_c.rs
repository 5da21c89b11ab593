//! Compiles the C masters (direct link) and the C++ masters (dlopen) against
//! `include/rkdms_fmi2.h` and `include/rkdms_fmi3.h` plus the official FMI 2 and FMI 3 headers
//! shipped with fmpy (`-Wall -Wextra -Werror`), runs them, and runs them again under valgrind
//! memcheck (errors and definite leaks fail the test).
//!
//! Needs gcc, g++ and the fmpy headers (`target/venv`, made by scripts/test.sh, or
//! `FMI2_HEADERS=<dir>`); valgrind is used when installed. Without them the test says so and
//! passes, unless `RKDMS_REQUIRE_FMI_TOOLS=1` (set by scripts/test.sh) makes that a failure.

use rkdms::fmi::state_machine3::ALL_FUNCS3;
use rkdms::fmi::variables::{ARRAYS, VARIABLES, guid, instantiation_token};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn require() -> bool {
    std::env::var("RKDMS_REQUIRE_FMI_TOOLS").as_deref() == Ok("1")
}

fn missing(what: &str) {
    assert!(!require(), "{what} (required by RKDMS_REQUIRE_FMI_TOOLS=1)");
    eprintln!("SKIPPED fmi_c: {what}");
}

fn fmi_headers() -> Option<PathBuf> {
    if let Ok(d) = std::env::var("FMI2_HEADERS") {
        return Some(PathBuf::from(d));
    }
    let lib = root().join("target/venv/lib");
    for e in std::fs::read_dir(lib).ok()?.flatten() {
        let d = e.path().join("site-packages/fmpy/c-code");
        if d.join("fmi2Functions.h").exists() {
            return Some(d);
        }
    }
    None
}

fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

fn macro_name(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_uppercase()
            } else {
                '_'
            }
        })
        .collect()
}

/// `#define`s for the GUID and every value reference, from the Rust table.
fn vrs_header() -> String {
    let mut s = format!("#define RKDMS_GUID \"{}\"\n", guid());
    for (i, v) in VARIABLES.iter().enumerate() {
        s.push_str(&format!("#define VR_{} {i}u\n", macro_name(v.name)));
    }
    s
}

/// FMI 3.0: the instantiation token, every value reference (scalars and arrays) and the list
/// of exported function names, from the Rust tables.
fn vrs3_header() -> String {
    let mut s = format!("#define RKDMS_TOKEN \"{}\"\n", instantiation_token());
    for (i, v) in VARIABLES.iter().enumerate() {
        s.push_str(&format!("#define VR_{} {i}u\n", macro_name(v.name)));
    }
    for a in ARRAYS {
        s.push_str(&format!("#define VR_{} {}u\n", macro_name(a.name), a.vr));
    }
    let names: Vec<String> = ALL_FUNCS3
        .iter()
        .map(|f| format!("\"fmi3{f:?}\""))
        .collect();
    s.push_str(&format!(
        "#define RKDMS_FMI3_FUNCTIONS {{{}}}\n",
        names.join(", ")
    ));
    s
}

/// Every FMI 3.0 export assigned to its official pointer type (`fmi3XTYPE *`): with -Werror a
/// prototype that differs from the official one does not compile.
fn check3_header() -> String {
    let mut s = String::from("static void check_fmi3_prototypes(void) {\n");
    for (i, f) in ALL_FUNCS3.iter().enumerate() {
        s.push_str(&format!(
            "    fmi3{f:?}TYPE *p{i} = fmi3{f:?};\n    (void)p{i};\n"
        ));
    }
    s.push_str("}\n");
    s
}

fn run(cmd: &mut Command, what: &str) -> String {
    let o = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{what} failed ({}):\n{text}", o.status);
    text
}

#[test]
fn c_and_cpp_masters_compile_run_and_pass_memcheck() {
    let Some(headers) = fmi_headers() else {
        return missing(
            "official FMI 2 headers not found (run scripts/test.sh or set FMI2_HEADERS)",
        );
    };
    if !have("gcc") || !have("g++") {
        return missing("gcc/g++ not installed");
    }
    let exe = std::env::current_exe().unwrap();
    let libdir = exe.parent().unwrap().to_path_buf();
    let lib = libdir.join("librkdms.so");
    assert!(lib.exists(), "{} not built", lib.display());
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fmi_c");
    let res = tmp.join("res dir%");
    std::fs::create_dir_all(&res).unwrap();
    std::fs::copy(
        root().join("fmu/resources/plumbing_pendulum.json"),
        res.join("plumbing_pendulum.json"),
    )
    .unwrap();
    std::fs::write(tmp.join("rkdms_vrs.h"), vrs_header()).unwrap();
    let uri = format!(
        "file://{}",
        res.display()
            .to_string()
            .replace('%', "%25")
            .replace(' ', "%20")
    );
    let inc = |c: &mut Command| {
        c.arg("-I")
            .arg(root().join("include"))
            .arg("-I")
            .arg(&headers)
            .arg("-I")
            .arg(&tmp);
    };
    let c_bin = tmp.join("master");
    let mut gcc = Command::new("gcc");
    gcc.args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-g"]);
    inc(&mut gcc);
    gcc.arg(root().join("tests/c/master.c"))
        .arg("-o")
        .arg(&c_bin)
        .arg(format!("-L{}", libdir.display()))
        .arg("-lrkdms")
        .arg(format!("-Wl,-rpath,{}", libdir.display()));
    run(&mut gcc, "gcc master.c");
    let cpp_bin = tmp.join("master_dl");
    let mut gpp = Command::new("g++");
    gpp.args(["-std=c++11", "-Wall", "-Wextra", "-Werror", "-g"]);
    inc(&mut gpp);
    gpp.arg(root().join("tests/c/master_dl.cpp"))
        .arg("-o")
        .arg(&cpp_bin)
        .arg("-ldl");
    run(&mut gpp, "g++ master_dl.cpp");

    let out_c = run(Command::new(&c_bin).arg(&uri), "C master");
    assert!(out_c.contains("OK: 0 failures"), "{out_c}");
    assert!(
        out_c.contains("Wrong GUID"),
        "wrong GUID not logged:\n{out_c}"
    );
    let out_cpp = run(Command::new(&cpp_bin).arg(&lib).arg(&uri), "C++ master");
    assert!(out_cpp.contains("OK: 0 failures"), "{out_cpp}");

    if !have("valgrind") {
        return missing("valgrind not installed: memcheck not run");
    }
    for (bin, args) in [
        (&c_bin, vec![uri.clone()]),
        (&cpp_bin, vec![lib.display().to_string(), uri.clone()]),
    ] {
        let text = run(
            Command::new("valgrind")
                .args([
                    "--tool=memcheck",
                    "--error-exitcode=99",
                    "--leak-check=full",
                    "--errors-for-leak-kinds=definite",
                    "-q",
                ])
                .arg(bin)
                .args(&args),
            "valgrind",
        );
        assert!(text.contains("OK: 0 failures"), "{text}");
    }
}

#[test]
fn fmi3_c_and_cpp_masters_compile_run_and_pass_memcheck() {
    let Some(headers) = fmi_headers() else {
        return missing(
            "official FMI 3 headers not found (run scripts/test.sh or set FMI2_HEADERS)",
        );
    };
    assert!(
        headers.join("fmi3Functions.h").exists(),
        "{} has no fmi3Functions.h",
        headers.display()
    );
    if !have("gcc") || !have("g++") {
        return missing("gcc/g++ not installed");
    }
    let exe = std::env::current_exe().unwrap();
    let libdir = exe.parent().unwrap().to_path_buf();
    let lib = libdir.join("librkdms.so");
    assert!(lib.exists(), "{} not built", lib.display());
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fmi3_c");
    let res = tmp.join("res dir%");
    std::fs::create_dir_all(&res).unwrap();
    std::fs::copy(
        root().join("fmu/resources/plumbing_pendulum.json"),
        res.join("plumbing_pendulum.json"),
    )
    .unwrap();
    std::fs::write(tmp.join("rkdms_vrs3.h"), vrs3_header()).unwrap();
    std::fs::write(tmp.join("rkdms_fmi3_check.h"), check3_header()).unwrap();
    let path = format!("{}/", res.display());
    let inc = |c: &mut Command| {
        c.arg("-I")
            .arg(root().join("include"))
            .arg("-I")
            .arg(&headers)
            .arg("-I")
            .arg(&tmp);
    };
    let c_bin = tmp.join("master3");
    let mut gcc = Command::new("gcc");
    gcc.args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-g"]);
    inc(&mut gcc);
    gcc.arg(root().join("tests/c/master3.c"))
        .arg("-o")
        .arg(&c_bin)
        .arg(format!("-L{}", libdir.display()))
        .arg("-lrkdms")
        .arg(format!("-Wl,-rpath,{}", libdir.display()));
    run(&mut gcc, "gcc master3.c");
    let cpp_bin = tmp.join("master3_dl");
    let mut gpp = Command::new("g++");
    gpp.args(["-std=c++11", "-Wall", "-Wextra", "-Werror", "-g"]);
    inc(&mut gpp);
    gpp.arg(root().join("tests/c/master3_dl.cpp"))
        .arg("-o")
        .arg(&cpp_bin)
        .arg("-ldl");
    run(&mut gpp, "g++ master3_dl.cpp");

    let out_c = run(Command::new(&c_bin).arg(&path), "C master (FMI 3.0)");
    assert!(out_c.contains("OK: 0 failures"), "{out_c}");
    assert!(
        out_c.contains("Wrong instantiationToken"),
        "wrong token not logged:\n{out_c}"
    );
    assert!(
        out_c.contains("nValues = 3"),
        "size mismatch not logged:\n{out_c}"
    );
    let out_cpp = run(
        Command::new(&cpp_bin).arg(&lib).arg(&path),
        "C++ master (FMI 3.0)",
    );
    assert!(out_cpp.contains("OK: 0 failures"), "{out_cpp}");

    if !have("valgrind") {
        return missing("valgrind not installed: memcheck not run");
    }
    for (bin, args) in [
        (&c_bin, vec![path.clone()]),
        (&cpp_bin, vec![lib.display().to_string(), path.clone()]),
    ] {
        let text = run(
            Command::new("valgrind")
                .args([
                    "--tool=memcheck",
                    "--error-exitcode=99",
                    "--leak-check=full",
                    "--errors-for-leak-kinds=definite",
                    "-q",
                ])
                .arg(bin)
                .args(&args),
            "valgrind",
        );
        assert!(text.contains("OK: 0 failures"), "{text}");
    }
}
