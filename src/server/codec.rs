//! The gRPC codec of recoil's services (and of their clients): protobuf through prost, with an
//! encoder whose buffer does not creep up.
//!
//! tonic encodes a stream's messages into one buffer per stream. With its default codec that
//! buffer starts at 8 KiB and grows while a message is written into it, doubling whenever the
//! bytes it has already handed to HTTP/2 cannot be reclaimed at that moment. A session's
//! replies (predicted and continuation frames, 20–50 KB each at 30 frames/s) therefore pushed
//! each stream's buffer up step by step, to twice its largest reply or more: heaptrack showed
//! this buffer as the only live memory that grew with the sessions' age (+5 MB over 3 minutes
//! at 300 sessions), and it was the soak's RSS warm-up (about +30 MiB over the first minutes at
//! 1,000 sessions).
//!
//! Here each stream's buffer starts at [`ENCODE_BUFFER`], and each message reserves its whole
//! encoded length before it is written, so a stream whose replies fit never grows its buffer;
//! a larger reply gets room for itself once. Decoding is prost's as tonic ships it. Every
//! server test that reads a reply goes through this encoder.

use std::marker::PhantomData;

use prost::Message;
use tonic::Status;
use tonic::codec::{BufferSettings, Codec, EncodeBuf, Encoder};

/// Bytes of each stream's encode buffer: room for a 43-joint reply at 30 frames/s.
pub const ENCODE_BUFFER: usize = 64 * 1024;
/// Encoded bytes after which the buffer is handed to HTTP/2 without waiting for more messages
/// (tonic's default).
pub const YIELD_THRESHOLD: usize = 32 * 1024;

/// Protobuf codec of the generated services and clients (`build.rs`'s `codec_path`).
#[derive(Debug, Clone, Copy)]
pub struct ProtoCodec<T, U>(PhantomData<(T, U)>);

impl<T, U> Default for ProtoCodec<T, U> {
    fn default() -> Self {
        Self(PhantomData)
    }
}

impl<T, U> Codec for ProtoCodec<T, U>
where
    T: Message + Send + 'static,
    U: Message + Default + Send + 'static,
{
    type Encode = T;
    type Decode = U;
    type Encoder = ReservingEncoder<T>;
    type Decoder = tonic_prost::ProstDecoder<U>;

    fn encoder(&mut self) -> Self::Encoder {
        ReservingEncoder(PhantomData)
    }

    fn decoder(&mut self) -> Self::Decoder {
        tonic_prost::ProstDecoder::new(BufferSettings::default())
    }
}

/// Encodes a message after reserving its whole length in the stream's buffer.
#[derive(Debug, Clone, Copy)]
pub struct ReservingEncoder<T>(PhantomData<T>);

impl<T: Message> Encoder for ReservingEncoder<T> {
    type Item = T;
    type Error = Status;

    fn encode(&mut self, item: T, buf: &mut EncodeBuf<'_>) -> Result<(), Status> {
        buf.reserve(item.encoded_len());
        item.encode(buf)
            .map_err(|e| Status::internal(format!("encoding a reply: {e}")))
    }

    fn buffer_settings(&self) -> BufferSettings {
        BufferSettings::new(ENCODE_BUFFER, YIELD_THRESHOLD)
    }
}
