//! Generates Rust bindings for reckon's own MAVLink messages from
//! `dialects/reckon.xml`. The `mavlink` crate already provides
//! `ardupilotmega`, so the `<include>` is stripped (in a copy written to
//! OUT_DIR) and only reckon's messages are generated; `src/link/dialect.rs`
//! combines both into one message enum.

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=dialects/reckon.xml");
    println!("cargo:rerun-if-changed=build.rs");
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR"));
    let xml = std::fs::read_to_string(manifest.join("dialects/reckon.xml"))
        .expect("read dialects/reckon.xml");
    let stripped: String = xml
        .lines()
        .filter(|l| !l.trim_start().starts_with("<include>"))
        .map(|l| format!("{l}\n"))
        .collect();
    let dir = out.join("dialect");
    std::fs::create_dir_all(&dir).expect("create OUT_DIR/dialect");
    let copy = dir.join("reckon.xml");
    std::fs::write(&copy, stripped).expect("write stripped reckon.xml");
    let result =
        mavlink_bindgen::generate(mavlink_bindgen::XmlDefinitions::Files(vec![copy]), &out)
            .unwrap_or_else(|e| panic!("mavlink-bindgen failed on dialects/reckon.xml: {e}"));
    let binding = result
        .bindings
        .iter()
        .find(|b| b.module_name == "reckon")
        .expect("mavlink-bindgen produced no `reckon` module");
    // The generated file starts with inner attributes, which `include!` cannot
    // take at item position: wrap it in a module block, where they are legal.
    let code = std::fs::read_to_string(&binding.rust_module).expect("read generated reckon.rs");
    let wrapped = format!(
        "#[allow(unexpected_cfgs, clippy::all, non_camel_case_types, non_snake_case, \
         deprecated, unused_imports, missing_docs)]\npub mod reckon {{\n{code}\n}}\n"
    );
    std::fs::write(out.join("reckon_mod.rs"), wrapped).expect("write reckon_mod.rs");
    // The generated code has cfg_attr(feature = ...) for features reckon does not have.
    println!("cargo::rustc-check-cfg=cfg(feature, values(\"serde\", \"arbitrary\", \"ts-rs\"))");
}
