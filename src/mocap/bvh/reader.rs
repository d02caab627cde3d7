//! The BVH reader: a small line-aware lexer for the hierarchy, then a byte-level scan of the
//! motion block (one frame per line).

use std::io::Read;
use std::sync::Arc;

use glam::{Quat, Vec3};

use super::MAX_INFLATED_BYTES;
use super::error::{BvhError, BvhErrorKind as K};
use crate::mocap::clip::Clip;
use crate::mocap::skeleton::{Channel, Skeleton};

/// Deepest joint nesting accepted.
const MAX_DEPTH: usize = 256;
/// Most joints accepted.
const MAX_JOINTS: usize = 4096;

/// Parses BVH bytes (plain or gzip-compressed) into a clip in the file's units.
pub fn parse(bytes: &[u8]) -> Result<Clip, BvhError> {
    if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::MultiGzDecoder::new(bytes)
            .take(MAX_INFLATED_BYTES)
            .read_to_end(&mut out)
            .map_err(|e| BvhError::new(0, K::Gzip(e.to_string())))?;
        return parse(&out);
    }
    match std::str::from_utf8(bytes) {
        Ok(text) => parse_str(text),
        Err(e) => {
            let line = 1 + bytes[..e.valid_up_to()]
                .iter()
                .filter(|&&b| b == b'\n')
                .count();
            Err(BvhError::new(line, K::NotText))
        }
    }
}

/// Parses BVH text into a clip in the file's units.
pub fn parse_str(text: &str) -> Result<Clip, BvhError> {
    let mut lex = Lexer {
        text,
        pos: 0,
        line: 1,
    };
    let mut skel = Skeleton {
        names: Vec::new(),
        parents: Vec::new(),
        offsets: Vec::new(),
        end_sites: Vec::new(),
        channels: Vec::new(),
        reference: None,
    };
    lex.expect_word("HIERARCHY")?;
    let (tok, line) = lex.token("ROOT")?;
    if !tok.eq_ignore_ascii_case("ROOT") {
        return Err(BvhError::new(
            line,
            K::Expected {
                expected: "ROOT",
                found: tok.into(),
            },
        ));
    }
    parse_joint(&mut lex, &mut skel, None, 0)?;
    let (tok, line) = lex.token("MOTION")?;
    if tok.eq_ignore_ascii_case("ROOT") {
        return Err(BvhError::new(line, K::MultipleRoots));
    }
    if !tok.eq_ignore_ascii_case("MOTION") {
        return Err(BvhError::new(
            line,
            K::Expected {
                expected: "MOTION",
                found: tok.into(),
            },
        ));
    }
    let frames_line = lex.label_line("Frames:")?;
    let frames: usize = frames_line
        .0
        .parse()
        .map_err(|_| BvhError::new(frames_line.1, K::NotANumber(frames_line.0.into())))?;
    if frames == 0 {
        return Err(BvhError::new(frames_line.1, K::ZeroFrames));
    }
    let (ft, ft_line) = lex.label_line("Frame Time:")?;
    let frame_time: f32 = ft
        .parse()
        .map_err(|_| BvhError::new(ft_line, K::NotANumber(ft.into())))?;
    if !(frame_time.is_finite() && frame_time > 0.0) {
        return Err(BvhError::new(ft_line, K::BadFrameTime(ft.into())));
    }
    let values = parse_motion(&text[lex.pos..], lex.line, frames, skel.channel_count())?;
    Ok(build_clip(skel, frame_time, frames, &values))
}

/// Reads one joint block (after its ROOT/JOINT keyword) and its children.
fn parse_joint(
    lex: &mut Lexer,
    skel: &mut Skeleton,
    parent: Option<usize>,
    depth: usize,
) -> Result<(), BvhError> {
    let (name, line) = lex.rest_of_line();
    if depth >= MAX_DEPTH {
        return Err(BvhError::new(line, K::TooDeep(MAX_DEPTH)));
    }
    if skel.len() >= MAX_JOINTS {
        return Err(BvhError::new(line, K::TooManyJoints(MAX_JOINTS)));
    }
    if name.is_empty() || name == "{" {
        return Err(BvhError::new(line, K::EmptyName));
    }
    if skel.index_of(name).is_some() {
        return Err(BvhError::new(line, K::DuplicateJoint(name.into())));
    }
    let me = skel.len();
    skel.names.push(name.to_string());
    skel.parents.push(parent);
    lex.expect_word("{")?;
    lex.expect_word("OFFSET")?;
    skel.offsets.push(lex.vec3()?);
    lex.expect_word("CHANNELS")?;
    skel.channels.push(lex.channels()?);
    loop {
        let (tok, line) = lex.token("JOINT, End Site or }")?;
        match tok {
            "}" => return Ok(()),
            t if t.eq_ignore_ascii_case("JOINT") => parse_joint(lex, skel, Some(me), depth + 1)?,
            t if t.eq_ignore_ascii_case("End") => {
                lex.expect_word("Site")?;
                lex.expect_word("{")?;
                lex.expect_word("OFFSET")?;
                let o = lex.vec3()?;
                lex.expect_word("}")?;
                skel.end_sites.push((me, o));
            }
            t if t.eq_ignore_ascii_case("ROOT") => {
                return Err(BvhError::new(line, K::MultipleRoots));
            }
            t => {
                return Err(BvhError::new(
                    line,
                    K::Expected {
                        expected: "JOINT, End Site or }",
                        found: t.into(),
                    },
                ));
            }
        }
    }
}

/// Tokens of the hierarchy, with line numbers.
struct Lexer<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
}

impl<'a> Lexer<'a> {
    fn skip_ws(&mut self) {
        let b = self.text.as_bytes();
        while self.pos < b.len() && b[self.pos].is_ascii_whitespace() {
            if b[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
    }

    /// The next whitespace-separated token and its line.
    fn token(&mut self, expected: &'static str) -> Result<(&'a str, usize), BvhError> {
        self.skip_ws();
        let b = self.text.as_bytes();
        let start = self.pos;
        while self.pos < b.len() && !b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(BvhError::new(self.line, K::UnexpectedEof { expected }));
        }
        Ok((&self.text[start..self.pos], self.line))
    }

    fn expect_word(&mut self, word: &'static str) -> Result<(), BvhError> {
        let (t, line) = self.token(word)?;
        if t.eq_ignore_ascii_case(word) {
            Ok(())
        } else {
            Err(BvhError::new(
                line,
                K::Expected {
                    expected: word,
                    found: t.into(),
                },
            ))
        }
    }

    /// The rest of the current line, trimmed (a joint name may hold spaces).
    fn rest_of_line(&mut self) -> (&'a str, usize) {
        let b = self.text.as_bytes();
        while self.pos < b.len() && (b[self.pos] == b' ' || b[self.pos] == b'\t') {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < b.len() && b[self.pos] != b'\n' {
            self.pos += 1;
        }
        (self.text[start..self.pos].trim(), self.line)
    }

    /// A line of the form `Label value` (label compared without case or inner spacing).
    fn label_line(&mut self, label: &'static str) -> Result<(&'a str, usize), BvhError> {
        self.skip_ws();
        let (line_text, line) = self.rest_of_line();
        let want: String = label.chars().filter(|c| !c.is_whitespace()).collect();
        let mut got = String::new();
        for (i, c) in line_text.char_indices() {
            if !c.is_whitespace() {
                got.push(c);
            }
            if got.len() == want.len() {
                if got.eq_ignore_ascii_case(&want) {
                    return Ok((line_text[i + c.len_utf8()..].trim(), line));
                }
                break;
            }
        }
        let found = if line_text.is_empty() {
            "end of file".to_string()
        } else {
            line_text.to_string()
        };
        Err(BvhError::new(
            line,
            K::Expected {
                expected: label,
                found,
            },
        ))
    }

    fn number(&mut self) -> Result<f32, BvhError> {
        let (t, line) = self.token("a number")?;
        let v: f32 = t
            .parse()
            .map_err(|_| BvhError::new(line, K::NotANumber(t.into())))?;
        if !v.is_finite() {
            return Err(BvhError::new(line, K::NotFinite(t.into())));
        }
        Ok(v)
    }

    fn vec3(&mut self) -> Result<Vec3, BvhError> {
        Ok(Vec3::new(self.number()?, self.number()?, self.number()?))
    }

    fn channels(&mut self) -> Result<Vec<Channel>, BvhError> {
        let (t, line) = self.token("a channel count")?;
        let n: usize = t
            .parse()
            .map_err(|_| BvhError::new(line, K::NotANumber(t.into())))?;
        if n > 6 {
            return Err(BvhError::new(line, K::TooManyChannels(n)));
        }
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let (t, line) = self.token("a channel name")?;
            let ch = Channel::parse(t)
                .ok_or_else(|| BvhError::new(line, K::UnknownChannel(t.into())))?;
            if out.contains(&ch) {
                return Err(BvhError::new(line, K::DuplicateChannel(t.into())));
            }
            out.push(ch);
        }
        Ok(out)
    }
}

/// Scans the motion block: `frames` lines of `channels` numbers each. `first_line` is the line
/// number where `text` starts.
fn parse_motion(
    text: &str,
    first_line: usize,
    frames: usize,
    channels: usize,
) -> Result<Vec<f32>, BvhError> {
    // Never trust the header's count for the allocation: bound it by what the text can hold.
    let cap = frames.min(text.len() / (channels.max(1) * 2) + 1) * channels;
    let mut values = Vec::with_capacity(cap);
    let mut line_no = first_line;
    let mut done = 0usize;
    let bytes = text.as_bytes();
    let mut start = 0usize;
    // The lexer stopped at the end of the Frame Time line, before its newline.
    if bytes.first() == Some(&b'\n') {
        start = 1;
        line_no += 1;
    }
    while start < bytes.len() {
        let end = memchr_newline(&bytes[start..]).map_or(bytes.len(), |i| start + i);
        let before = values.len();
        let mut found = 0usize;
        // Fields are separated by spaces, tabs and CRs; scanned by hand (a `split` with a
        // character set was a third of the parse time).
        let mut i = start;
        while i < end {
            while i < end && matches!(bytes[i], b' ' | b'\t' | b'\r') {
                i += 1;
            }
            let f0 = i;
            while i < end && !matches!(bytes[i], b' ' | b'\t' | b'\r') {
                i += 1;
            }
            if f0 == i {
                break;
            }
            found += 1;
            if found > channels {
                continue;
            }
            // ASCII separators: the byte indices are char boundaries.
            let field = &text[f0..i];
            let v: f32 = field
                .parse()
                .map_err(|_| BvhError::new(line_no, K::NotANumber(field.into())))?;
            if !v.is_finite() {
                return Err(BvhError::new(line_no, K::NotFinite(field.into())));
            }
            values.push(v);
        }
        if found > 0 {
            if done == frames {
                return Err(BvhError::new(line_no, K::ExtraFrames { expected: frames }));
            }
            if found != channels {
                values.truncate(before);
                return Err(BvhError::new(
                    line_no,
                    K::ChannelCount {
                        expected: channels,
                        found,
                    },
                ));
            }
            done += 1;
        }
        start = end + 1;
        line_no += 1;
    }
    if done < frames {
        return Err(BvhError::new(
            line_no.saturating_sub(1).max(first_line),
            K::TruncatedMotion {
                expected: frames,
                found: done,
            },
        ));
    }
    Ok(values)
}

fn memchr_newline(b: &[u8]) -> Option<usize> {
    b.iter().position(|&c| c == b'\n')
}

/// Turns raw channel values into a clip (struct-of-arrays, quaternions).
fn build_clip(skel: Skeleton, frame_time: f32, frames: usize, values: &[f32]) -> Clip {
    let n = skel.len();
    let per_frame = skel.channel_count();
    let with_trans = skel.has_joint_translations();
    let mut root_translation = Vec::with_capacity(frames);
    let mut rotations = Vec::with_capacity(frames * n);
    let mut translations = with_trans.then(|| Vec::with_capacity(frames * n));
    for f in 0..frames {
        let row = &values[f * per_frame..(f + 1) * per_frame];
        let mut k = 0;
        for j in 0..n {
            let mut t = skel.offsets[j];
            let mut q = Quat::IDENTITY;
            for &ch in &skel.channels[j] {
                let v = row[k];
                k += 1;
                if ch.is_position() {
                    t[ch.axis()] = v;
                } else {
                    let a = v.to_radians();
                    q *= match ch.axis() {
                        0 => Quat::from_rotation_x(a),
                        1 => Quat::from_rotation_y(a),
                        _ => Quat::from_rotation_z(a),
                    };
                }
            }
            if j == 0 {
                root_translation.push(t);
            }
            if let Some(tr) = translations.as_mut() {
                tr.push(t);
            }
            rotations.push(q.normalize());
        }
    }
    Clip {
        skeleton: Arc::new(skel),
        frame_time,
        root_translation,
        rotations,
        translations,
    }
}
