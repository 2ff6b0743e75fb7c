//! Links Debian's shared IPOPT (coinor-libipopt-dev) for the C interface in
//! `src/nmpc/ipopt_ffi.rs`. No bindgen/cmake: the dozen C declarations are written by hand.
fn main() {
    println!("cargo:rerun-if-env-changed=IPOPT_LIB_DIR");
    if let Ok(dir) = std::env::var("IPOPT_LIB_DIR") {
        println!("cargo:rustc-link-search=native={dir}");
    }
    println!("cargo:rustc-link-lib=dylib=ipopt");
}
