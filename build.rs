//! Generates the Rust bindings of fieldpilot's own MAVLink messages (`dialects/fieldpilot.xml`)
//! with mavlink-bindgen. Only that one file is read (a README or backup in `dialects/` can
//! never become a dialect), no git and no network, and any error fails the build.
//!
//! The XML includes upstream `common.xml` for pymavlink's mavgen, which resolves it from its
//! own copy. The standard messages in Rust come from the `mavlink` crate, so the include is
//! dropped before generation and the result holds our messages only; `src/wire/dialect.rs`
//! joins the two into one message type.

use std::path::PathBuf;

fn main() {
    let xml = PathBuf::from("dialects/fieldpilot.xml");
    println!("cargo:rerun-if-changed={}", xml.display());
    println!("cargo:rerun-if-changed=build.rs");
    let text = match std::fs::read_to_string(&xml) {
        Ok(t) => t,
        Err(e) => panic!("cannot read {}: {e}", xml.display()),
    };
    let standalone = text.replace("<include>common.xml</include>", "");
    let out =
        PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|e| panic!("OUT_DIR: {e}"))).join("fieldpilot_dialect");
    if let Err(e) = std::fs::create_dir_all(&out) {
        panic!("cannot create {}: {e}", out.display());
    }
    let xml_out = out.join("fieldpilot.xml");
    if let Err(e) = std::fs::write(&xml_out, standalone) {
        panic!("cannot write {}: {e}", xml_out.display());
    }
    let generated = match mavlink_bindgen::generate(mavlink_bindgen::XmlDefinitions::Files(vec![xml_out]), &out) {
        Ok(g) => g,
        Err(e) => panic!("mavlink-bindgen failed on {}: {e}", xml.display()),
    };
    // A module file with an absolute #[path], so `src/wire/dialect.rs` can include! it (the
    // generated file starts with inner attributes, which include! alone does not allow).
    let Some(binding) = generated.bindings.first() else { panic!("mavlink-bindgen produced no module") };
    let wrapper = format!(
        "#[allow(missing_docs, unexpected_cfgs, non_camel_case_types, non_snake_case, clippy::all, clippy::pedantic, clippy::unwrap_used)]\n#[path = {:?}]\npub mod generated;\n",
        binding.rust_module
    );
    if let Err(e) = std::fs::write(out.join("wrapper.rs"), wrapper) {
        panic!("cannot write the dialect wrapper: {e}");
    }
}
