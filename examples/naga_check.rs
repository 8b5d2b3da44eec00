fn main() {
    let p = std::env::args().nth(1).unwrap();
    let src = std::fs::read_to_string(&p).unwrap();
    let m = match naga::front::wgsl::parse_str(&src) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{}", e.emit_to_string(&src));
            std::process::exit(1)
        }
    };
    match naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::FLOAT64,
    )
    .validate(&m)
    {
        Ok(_) => println!("ok"),
        Err(e) => {
            eprintln!("{}", e.emit_to_string(&src));
            std::process::exit(1)
        }
    }
    println!("wg bytes {}", atwood::gpu::workgroup_bytes(&src).unwrap());
}
