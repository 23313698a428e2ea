//! Let `cargo test` binaries find libpython at run time (the extension module
//! itself is linked by maturin and needs nothing from here).

fn main() {
    pyo3_build_config::add_libpython_rpath_link_args();
}
