//! Compiles every `glsl/**/*.comp` to SPIR-V with glslangValidator (Debian: glslang-tools),
//! and, with the `openni` feature, generates the OpenNI2 C API bindings with bindgen.

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    compile_shaders(&out);
    #[cfg(feature = "openni")]
    openni_bindings(&out);
}

fn find_comp(dir: &Path, found: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            find_comp(&p, found);
        } else if p.extension().is_some_and(|e| e == "comp") {
            found.push(p);
        }
    }
}

fn compile_shaders(out: &Path) {
    println!("cargo:rerun-if-changed=glsl");
    let mut shaders = Vec::new();
    find_comp(Path::new("glsl"), &mut shaders);
    let mut failures = Vec::new();
    for src in &shaders {
        let name = src.file_stem().unwrap().to_string_lossy().to_string();
        let spv = out.join(format!("{name}.spv"));
        let dep = out.join(format!("{name}.d"));
        let result = Command::new("glslangValidator")
            .args([
                "-V",
                "--target-env",
                "vulkan1.2",
                "--quiet",
                "-Iglsl/common",
            ])
            .arg("--depfile")
            .arg(&dep)
            .arg("-o")
            .arg(&spv)
            .arg(src)
            .output();
        let output = match result {
            Ok(o) => o,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => panic!(
                "glslangValidator was not found on PATH: install the Debian package glslang-tools \
                 (apt-get install glslang-tools)"
            ),
            Err(e) => panic!("cannot run glslangValidator: {e}"),
        };
        if !output.status.success() {
            failures.push(format!(
                "{}:\n{}{}",
                src.display(),
                String::from_utf8_lossy(&output.stdout),
                String::from_utf8_lossy(&output.stderr)
            ));
            continue;
        }
        // The depfile is `out.spv: src inc1 inc2 ...` (make syntax, `\` line continuations).
        if let Ok(text) = std::fs::read_to_string(&dep) {
            let deps = text.replace("\\\n", " ");
            if let Some((_, files)) = deps.split_once(": ") {
                for f in files.split_whitespace() {
                    println!("cargo:rerun-if-changed={f}");
                }
            }
        }
    }
    if !failures.is_empty() {
        panic!("shader compilation failed:\n{}", failures.join("\n"));
    }
}

#[cfg(feature = "openni")]
fn openni_bindings(out: &Path) {
    let include = ["/usr/include/openni2", "/usr/local/include/openni2"]
        .into_iter()
        .map(PathBuf::from)
        .find(|p| p.join("OniCAPI.h").exists())
        .unwrap_or_else(|| {
            panic!(
                "OpenNI2 headers (OniCAPI.h) not found in /usr/include/openni2: install the Debian \
                 packages libopenni2-dev libopenni2-0 libclang-dev, or build without OpenNI2 with \
                 --no-default-features"
            )
        });
    println!("cargo:rustc-link-lib=OpenNI2");
    // Quirk (measured with libclang 14 on OpenNI2 2.2): the plain C header refers to
    // `_OniDevice` without the `struct` tag, which clang rejects; typedef the three handles first.
    let wrapper = "typedef struct _OniDevice _OniDevice;\n\
                   typedef struct _OniStream _OniStream;\n\
                   typedef struct _OniRecorder _OniRecorder;\n\
                   #include <OniCAPI.h>\n";
    let bindings = bindgen::Builder::default()
        .header_contents("openni_wrapper.h", wrapper)
        .clang_arg(format!("-I{}", include.display()))
        .allowlist_function("oni.*")
        .allowlist_type("Oni.*|_Oni.*")
        .allowlist_var("ONI_.*")
        .derive_default(true)
        .layout_tests(false)
        .generate()
        .unwrap_or_else(|e| {
            panic!(
                "bindgen could not read OniCAPI.h ({e}): install libclang-dev, or build with \
                 --no-default-features"
            )
        });
    bindings
        .write_to_file(out.join("openni_bindings.rs"))
        .expect("write openni_bindings.rs");
}
