//! Compiles proto/recoil/v1/*.proto into tonic client and server code, with a descriptor set for
//! gRPC reflection. protoc comes from the `protoc-bin-vendored` crate: no system install needed.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protoc = protoc_bin_vendored::protoc_bin_path()?;
    // SAFETY: build scripts are single-threaded; nothing else reads the environment meanwhile.
    unsafe { std::env::set_var("PROTOC", protoc) };
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    let protos = [
        "proto/recoil/v1/types.proto",
        "proto/recoil/v1/recoil.proto",
    ];
    tonic_prost_build::configure()
        // Protobuf as prost encodes it, with a stream encode buffer that does not creep up
        // (src/server/codec.rs).
        .codec_path("crate::server::codec::ProtoCodec")
        .file_descriptor_set_path(out.join("recoil_v1_descriptor.bin"))
        .compile_protos(&protos, &["proto"])?;
    println!("cargo:rerun-if-changed=proto");
    Ok(())
}
