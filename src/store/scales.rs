//! Dimension scales: what makes netCDF-4 readers (xarray's `h5netcdf` and `netcdf4`
//! engines, h5py's `Dataset.dims`) see named dimensions and their coordinates.
//!
//! The HDF5 convention (the H5DS interface of the HDF5 library):
//!
//! - a coordinate dataset (a *scale*) carries `CLASS = "DIMENSION_SCALE"`, `NAME`, and
//!   `REFERENCE_LIST`: the (dataset, axis) pairs that use it, as a compound of an object
//!   reference and an axis number;
//! - a dataset names the scale of each axis in `DIMENSION_LIST`: per axis, a
//!   variable-length list of object references.
//!
//! `hdf5-pure` 0.47 writes neither an object-reference nor a compound attribute. So the
//! encoder writes in their place attributes of a kind it can write and of the same size in
//! the object header: `DIMENSION_LIST` as one variable-length string of 8 distinct bytes per
//! axis (the same layout: a variable-length sequence per axis, its elements in a global heap
//! collection), `REFERENCE_LIST` as bytes. Once the file is complete, and every object is at
//! its final address, [`attach`] finds each placeholder by walking the file from its
//! superblock, checks its header's checksum and that it is the placeholder written, and only
//! then writes the real attribute over it:
//! the datatype, the sequence lengths, the heap objects (now the scales' addresses) and the
//! header chunk's checksum. No byte moves and the file does not grow. The same pass marks
//! the scales' `CLASS` and `NAME` (fixed-width strings one byte longer than their text,
//! which `hdf5-pure` pads with nulls) as null-terminated, which the HDF5 library's H5DS
//! functions require.
//!
//! [`attach`] reads only the structures that `hdf5-pure` writes (superblock version 2 or 3,
//! version 2 object headers, links stored in the header) and refuses any other with an
//! error naming the object, so a change of encoder shows up as a failed write in the tests,
//! never as a wrong file.

use std::collections::HashMap;
use std::io::{Read, Seek, SeekFrom, Write};

/// The value of `CLASS` on a scale.
pub const SCALE_CLASS: &str = "DIMENSION_SCALE";

/// The `NAME` netCDF-4 gives a dimension that has no coordinate values (a dimension-only
/// scale, which netCDF readers do not list as a variable), followed by the size in `%10d`.
pub const DIMENSION_ONLY_NAME: &str = "This is a netCDF dimension but not a netCDF variable.";

/// Bytes of each axis's placeholder in `DIMENSION_LIST` (one object reference).
const REF_BYTES: usize = 8;
/// Bytes of one `REFERENCE_LIST` element: an object reference and a `u32` axis.
const REFERENCE_LIST_ELEMENT: usize = 12;
/// The byte that fills a `REFERENCE_LIST` placeholder.
const REFERENCE_LIST_FILL: u8 = 0xA5;

/// One dataset's dimension scales: `path` (from the root, no leading slash) names in axis
/// order the scales `scales` (paths too).
#[derive(Debug, Clone, PartialEq)]
pub struct Attachment {
    /// The dataset.
    pub path: String,
    /// The scale of each axis.
    pub scales: Vec<String>,
    /// The placeholder text of each axis (distinct across the file).
    pub tokens: Vec<String>,
}

/// What [`attach`] fills in: each dataset's `DIMENSION_LIST` and each scale's
/// `REFERENCE_LIST`, as the encoder wrote their placeholders.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plan {
    /// The datasets with dimensions.
    pub datasets: Vec<Attachment>,
    /// Each scale with the (dataset, axis) pairs that use it, in the order of `datasets`.
    pub scales: Vec<(String, Vec<(String, u32)>)>,
    /// Every scale, used or not: its `CLASS` and `NAME` are made null-terminated.
    pub all_scales: Vec<String>,
    /// Where each scale is in `scales` (a sweep with series has several per run).
    index: HashMap<String, usize>,
    next_token: u64,
}

impl Plan {
    /// Records that the dataset `path` has the scales `scales`, and returns the placeholder
    /// texts of its `DIMENSION_LIST`.
    pub fn add(&mut self, path: &str, scales: Vec<String>) -> Vec<String> {
        let tokens: Vec<String> = scales
            .iter()
            .map(|_| {
                self.next_token += 1;
                format!("{:08}", self.next_token)
            })
            .collect();
        for (axis, s) in scales.iter().enumerate() {
            let at = *self.index.entry(s.clone()).or_insert_with(|| {
                self.scales.push((s.clone(), Vec::new()));
                self.scales.len() - 1
            });
            self.scales[at].1.push((path.to_string(), axis as u32));
        }
        self.datasets.push(Attachment {
            path: path.to_string(),
            scales,
            tokens: tokens.clone(),
        });
        tokens
    }

    /// Records that `path` is a scale (its `CLASS` and `NAME` written as fixed-width
    /// strings).
    pub fn scale(&mut self, path: &str) {
        self.all_scales.push(path.to_string());
    }

    /// The (dataset, axis) pairs that use the scale `path`.
    pub fn users(&self, path: &str) -> &[(String, u32)] {
        self.index.get(path).map_or(&[], |&k| &self.scales[k].1)
    }

    /// How many (dataset, axis) pairs use the scale `path`.
    pub fn uses(&self, path: &str) -> usize {
        self.users(path).len()
    }
}

/// The bytes of the `REFERENCE_LIST` placeholder of a scale that `uses` (dataset, axis)
/// pairs use: as many as make its attribute message as long as the real one.
pub fn reference_list_placeholder(uses: usize) -> Vec<u8> {
    // The placeholder's datatype (an 8-bit integer: 12 bytes) is shorter than the real
    // compound's; the difference goes into the data.
    let extra = compound_datatype().len() - 12;
    vec![REFERENCE_LIST_FILL; extra + uses * REFERENCE_LIST_ELEMENT]
}

/// Why [`attach`] refused.
#[derive(Debug, thiserror::Error)]
pub enum ScaleError {
    /// The file could not be read or written.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The file is not laid out as expected.
    #[error("dimension scales: {0}")]
    Layout(String),
}

fn layout(what: impl Into<String>) -> ScaleError {
    ScaleError::Layout(what.into())
}

/// Random access to the file's bytes: the encoder's buffer or the file on disk.
pub trait Image {
    /// `len` bytes at `at`.
    fn read_at(&mut self, at: u64, len: usize) -> std::io::Result<Vec<u8>>;
    /// Writes `bytes` at `at` (inside the file: nothing is appended).
    fn write_at(&mut self, at: u64, bytes: &[u8]) -> std::io::Result<()>;
}

impl Image for Vec<u8> {
    fn read_at(&mut self, at: u64, len: usize) -> std::io::Result<Vec<u8>> {
        let at = at as usize;
        self.get(at..at + len)
            .map(<[u8]>::to_vec)
            .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "past the end"))
    }
    fn write_at(&mut self, at: u64, bytes: &[u8]) -> std::io::Result<()> {
        let at = at as usize;
        self.get_mut(at..at + bytes.len())
            .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "past the end"))?
            .copy_from_slice(bytes);
        Ok(())
    }
}

impl Image for std::fs::File {
    fn read_at(&mut self, at: u64, len: usize) -> std::io::Result<Vec<u8>> {
        let mut b = vec![0; len];
        self.seek(SeekFrom::Start(at))?;
        self.read_exact(&mut b)?;
        Ok(b)
    }
    fn write_at(&mut self, at: u64, bytes: &[u8]) -> std::io::Result<()> {
        self.seek(SeekFrom::Start(at))?;
        self.write_all(bytes)
    }
}

/// Bob Jenkins' lookup3 `hashlittle` with seed 0: the checksum of HDF5's version 2
/// metadata. [`attach`] checks it on every chunk it reads before writing one.
pub fn lookup3(data: &[u8]) -> u32 {
    let mut a = 0xdead_beef_u32.wrapping_add(data.len() as u32);
    let (mut b, mut c) = (a, a);
    let word = |k: &[u8], i: usize| u32::from_le_bytes([k[i], k[i + 1], k[i + 2], k[i + 3]]);
    let mut k = data;
    while k.len() > 12 {
        a = a.wrapping_add(word(k, 0));
        b = b.wrapping_add(word(k, 4));
        c = c.wrapping_add(word(k, 8));
        // mix(a, b, c)
        a = a.wrapping_sub(c) ^ c.rotate_left(4);
        c = c.wrapping_add(b);
        b = b.wrapping_sub(a) ^ a.rotate_left(6);
        a = a.wrapping_add(c);
        c = c.wrapping_sub(b) ^ b.rotate_left(8);
        b = b.wrapping_add(a);
        a = a.wrapping_sub(c) ^ c.rotate_left(16);
        c = c.wrapping_add(b);
        b = b.wrapping_sub(a) ^ a.rotate_left(19);
        a = a.wrapping_add(c);
        c = c.wrapping_sub(b) ^ b.rotate_left(4);
        b = b.wrapping_add(a);
        k = &k[12..];
    }
    if k.is_empty() {
        return c;
    }
    let mut tail = [0u8; 12];
    tail[..k.len()].copy_from_slice(k);
    a = a.wrapping_add(word(&tail, 0));
    b = b.wrapping_add(word(&tail, 4));
    c = c.wrapping_add(word(&tail, 8));
    // final(a, b, c)
    c = (c ^ b).wrapping_sub(b.rotate_left(14));
    a = (a ^ c).wrapping_sub(c.rotate_left(11));
    b = (b ^ a).wrapping_sub(a.rotate_left(25));
    c = (c ^ b).wrapping_sub(b.rotate_left(16));
    a = (a ^ c).wrapping_sub(c.rotate_left(4));
    b = (b ^ a).wrapping_sub(a.rotate_left(14));
    (c ^ b).wrapping_sub(b.rotate_left(24))
}

fn u16_at(b: &[u8], i: usize) -> usize {
    u16::from_le_bytes([b[i], b[i + 1]]) as usize
}

fn u32_at(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes(b[i..i + 4].try_into().unwrap())
}

fn u64_at(b: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(b[i..i + 8].try_into().unwrap())
}

/// The unsigned number at `*p` of the width (1, 2, 4 or 8 bytes) that the two low bits of
/// `flags` give, as an object header's first chunk size and a link's name length are
/// stored; `*p` moves past it.
fn sized(b: &[u8], p: &mut usize, flags: u8) -> usize {
    let width = 1usize << (flags & 3);
    let mut v = [0u8; 8];
    v[..width].copy_from_slice(&b[*p..*p + width]);
    *p += width;
    u64::from_le_bytes(v) as usize
}

/// One chunk of an object header: its address and bytes (signature to checksum).
struct Chunk {
    at: u64,
    bytes: Vec<u8>,
}

/// One message of an object header: the chunk it is in, where its body starts in the
/// chunk's bytes, its type and its size.
struct Message {
    chunk: usize,
    body: usize,
    kind: u8,
    size: usize,
}

/// An object header (version 2): its chunks and messages.
struct Header {
    chunks: Vec<Chunk>,
    messages: Vec<Message>,
}

impl Header {
    fn body(&self, m: &Message) -> &[u8] {
        &self.chunks[m.chunk].bytes[m.body..m.body + m.size]
    }

    /// Reads the header at `at`, checking each chunk's checksum.
    fn read(img: &mut impl Image, at: u64, what: &str) -> Result<Header, ScaleError> {
        let head = img.read_at(at, 6 + 16 + 4 + 8)?;
        if &head[..4] != b"OHDR" || head[4] != 2 {
            return Err(layout(format!(
                "{what}: not a version 2 object header at {at}"
            )));
        }
        let flags = head[5];
        let mut p = 6;
        if flags & 0x20 != 0 {
            p += 16;
        }
        if flags & 0x10 != 0 {
            p += 4;
        }
        let first = sized(&head, &mut p, flags);
        let order = flags & 0x04 != 0;
        let mut h = Header {
            chunks: vec![Chunk {
                at,
                bytes: img.read_at(at, p + first + 4)?,
            }],
            messages: Vec::new(),
        };
        let mut pending = vec![(0usize, p)];
        while let Some((c, start)) = pending.pop() {
            let bytes = h.chunks[c].bytes.clone();
            let n = bytes.len();
            if lookup3(&bytes[..n - 4]) != u32_at(&bytes, n - 4) {
                return Err(layout(format!(
                    "{what}: a header chunk's checksum is wrong"
                )));
            }
            let header_len = if order { 6 } else { 4 };
            let mut q = start;
            while q + header_len <= n - 4 {
                let kind = bytes[q];
                let size = u16_at(&bytes, q + 1);
                let body = q + header_len;
                if body + size > n - 4 {
                    return Err(layout(format!("{what}: a message runs past its chunk")));
                }
                if kind == 0x10 {
                    let (addr, len) = (u64_at(&bytes, body), u64_at(&bytes, body + 8));
                    let block = img.read_at(addr, len as usize)?;
                    if &block[..4] != b"OCHK" {
                        return Err(layout(format!("{what}: a continuation is not OCHK")));
                    }
                    h.chunks.push(Chunk {
                        at: addr,
                        bytes: block,
                    });
                    pending.push((h.chunks.len() - 1, 4));
                }
                h.messages.push(Message {
                    chunk: c,
                    body,
                    kind,
                    size,
                });
                q = body + size;
            }
        }
        Ok(h)
    }

    /// The hard links of a group header: name and address.
    fn links(&self, what: &str) -> Result<HashMap<String, u64>, ScaleError> {
        let mut out = HashMap::new();
        for m in &self.messages {
            let b = self.body(m);
            match m.kind {
                // Link info: dense storage has a fractal heap.
                0x02 => {
                    let p = 2 + if b[1] & 1 != 0 { 8 } else { 0 };
                    if u64_at(b, p) != u64::MAX {
                        return Err(layout(format!("{what}: links in dense storage")));
                    }
                }
                0x11 => return Err(layout(format!("{what}: a version 1 group"))),
                0x06 => {
                    let flags = b[1];
                    let mut p = 2;
                    let mut kind = 0;
                    if flags & 0x08 != 0 {
                        kind = b[p];
                        p += 1;
                    }
                    if flags & 0x04 != 0 {
                        p += 8;
                    }
                    if flags & 0x10 != 0 {
                        p += 1;
                    }
                    let len = sized(b, &mut p, flags);
                    let name = String::from_utf8_lossy(&b[p..p + len]).into_owned();
                    if kind == 0 {
                        out.insert(name, u64_at(b, p + len));
                    }
                }
                _ => {}
            }
        }
        Ok(out)
    }

    /// The attribute message named `name`: its index in `messages` and where its
    /// datatype, dataspace and data start in its body.
    fn attribute(&self, name: &str) -> Option<(usize, AttrLayout)> {
        self.messages.iter().enumerate().find_map(|(i, m)| {
            if m.kind != 0x0C {
                return None;
            }
            let b = self.body(m);
            let a = AttrLayout::of(b)?;
            (a.name_len == name.len() + 1
                && b.get(a.name..a.name + name.len()) == Some(name.as_bytes()))
            .then_some((i, a))
        })
    }

    /// Writes `body` as message `i`'s body and stamps the chunk's checksum.
    fn rewrite(&mut self, img: &mut impl Image, i: usize, body: &[u8]) -> Result<(), ScaleError> {
        let m = &self.messages[i];
        debug_assert_eq!(body.len(), m.size);
        let chunk = &mut self.chunks[m.chunk];
        chunk.bytes[m.body..m.body + m.size].copy_from_slice(body);
        let n = chunk.bytes.len();
        let sum = lookup3(&chunk.bytes[..n - 4]);
        chunk.bytes[n - 4..].copy_from_slice(&sum.to_le_bytes());
        img.write_at(chunk.at, &chunk.bytes)?;
        Ok(())
    }
}

/// Where the parts of a version 2 or 3 attribute message start.
struct AttrLayout {
    name: usize,
    name_len: usize,
    datatype: usize,
    dataspace: usize,
    data: usize,
}

impl AttrLayout {
    fn of(b: &[u8]) -> Option<AttrLayout> {
        let version = *b.first()?;
        if !(version == 2 || version == 3) || b[1] != 0 {
            return None;
        }
        let (name_len, dt, ds) = (u16_at(b, 2), u16_at(b, 4), u16_at(b, 6));
        let name = if version == 3 { 9 } else { 8 };
        let datatype = name + name_len;
        Some(AttrLayout {
            name,
            name_len,
            datatype,
            dataspace: datatype + dt,
            data: datatype + dt + ds,
        })
    }
}

/// The object reference datatype (version 1, class 7, 8 bytes).
fn reference_datatype() -> Vec<u8> {
    let mut d = vec![0x17, 0, 0, 0];
    d.extend_from_slice(&8u32.to_le_bytes());
    d
}

/// `H5T_VLEN` of object references (version 1, class 9, a sequence of 16-byte elements).
fn vlen_reference_datatype() -> Vec<u8> {
    let mut d = vec![0x19, 0, 0, 0];
    d.extend_from_slice(&16u32.to_le_bytes());
    d.extend(reference_datatype());
    d
}

/// The compound of `REFERENCE_LIST` (version 3): `dataset`, an object reference at 0, and
/// `dimension`, a little-endian `u32` at 8.
fn compound_datatype() -> Vec<u8> {
    let mut d = vec![0x36, 2, 0, 0];
    d.extend_from_slice(&(REFERENCE_LIST_ELEMENT as u32).to_le_bytes());
    d.extend_from_slice(b"dataset\0");
    d.push(0);
    d.extend(reference_datatype());
    d.extend_from_slice(b"dimension\0");
    d.push(8);
    d.extend_from_slice(&[0x10, 0, 0, 0]);
    d.extend_from_slice(&4u32.to_le_bytes());
    d.extend_from_slice(&0u16.to_le_bytes());
    d.extend_from_slice(&32u16.to_le_bytes());
    d
}

/// The body of an attribute message (version 2 when `a` is, else 3, as the placeholder)
/// named as in `old`, with `datatype`, `old`'s dataspace and `data`.
fn attribute_body(old: &[u8], a: &AttrLayout, datatype: &[u8], data: &[u8]) -> Vec<u8> {
    let mut b = old[..a.datatype].to_vec();
    b[4..6].copy_from_slice(&(datatype.len() as u16).to_le_bytes());
    b.extend_from_slice(datatype);
    b.extend_from_slice(&old[a.dataspace..a.data]);
    b.extend_from_slice(data);
    b
}

/// The file's objects by path, read as they are asked for.
struct Tree {
    root: u64,
    groups: HashMap<String, HashMap<String, u64>>,
}

impl Tree {
    fn open(img: &mut impl Image) -> Result<Tree, ScaleError> {
        let sb = img.read_at(0, 48)?;
        if &sb[..8] != b"\x89HDF\r\n\x1a\n" || !(sb[8] == 2 || sb[8] == 3) {
            return Err(layout("not a version 2 or 3 superblock"));
        }
        if sb[9] != 8 || sb[10] != 8 || u64_at(&sb, 12) != 0 {
            return Err(layout("offsets or lengths not 8 bytes, or a base address"));
        }
        if lookup3(&sb[..44]) != u32_at(&sb, 44) {
            return Err(layout("the superblock's checksum is wrong"));
        }
        Ok(Tree {
            root: u64_at(&sb, 36),
            groups: HashMap::new(),
        })
    }

    /// The address of the object at `path` (no leading slash).
    fn address(&mut self, img: &mut impl Image, path: &str) -> Result<u64, ScaleError> {
        let mut at = self.root;
        let mut walked = String::new();
        for part in path.split('/').filter(|p| !p.is_empty()) {
            if !self.groups.contains_key(&walked) {
                let links = Header::read(img, at, &format!("/{walked}"))?.links(&walked)?;
                self.groups.insert(walked.clone(), links);
            }
            at = *self.groups[&walked]
                .get(part)
                .ok_or_else(|| layout(format!("/{walked}: no link {part}")))?;
            if !walked.is_empty() {
                walked.push('/');
            }
            walked.push_str(part);
        }
        Ok(at)
    }
}

/// Reads the global heap collection at `at`: each object's index, data offset and size.
fn heap_objects(img: &mut impl Image, at: u64) -> Result<Vec<(u16, u64, usize)>, ScaleError> {
    let head = img.read_at(at, 16)?;
    if &head[..4] != b"GCOL" || head[4] != 1 {
        return Err(layout(format!("no global heap collection at {at}")));
    }
    let size = u64_at(&head, 8) as usize;
    let b = img.read_at(at, size)?;
    let mut out = Vec::new();
    let mut p = 16;
    while p + 16 <= size {
        let index = u16_at(&b, p) as u16;
        if index == 0 {
            break;
        }
        let len = u64_at(&b, p + 8) as usize;
        out.push((index, at + p as u64 + 16, len));
        p += 16 + len.div_ceil(8) * 8;
    }
    Ok(out)
}

/// Fills in the dimension scales of `plan` in the complete file `img` (see the module's
/// documentation). Every placeholder is checked before it is written over.
pub fn attach(img: &mut impl Image, plan: &Plan) -> Result<(), ScaleError> {
    if plan.datasets.is_empty() && plan.all_scales.is_empty() {
        return Ok(());
    }
    let mut tree = Tree::open(img)?;
    let mut heaps: HashMap<u64, Vec<(u16, u64, usize)>> = HashMap::new();
    for d in &plan.datasets {
        dimension_list(img, &mut tree, &mut heaps, d)?;
    }
    // Each scale's header is read once for both of its attributes' kinds.
    for scale in &plan.all_scales {
        let what = format!("/{scale}");
        let at = tree.address(img, scale)?;
        let mut header = Header::read(img, at, &what)?;
        let users = plan.users(scale);
        if !users.is_empty() {
            reference_list(img, &mut tree, &mut header, &what, users)?;
        }
        null_terminate(img, &mut header, &what)?;
    }
    Ok(())
}

/// Writes the dataset `d`'s `DIMENSION_LIST` over its placeholder: each axis's heap object
/// becomes its scale's address, the datatype a variable length of references.
fn dimension_list(
    img: &mut impl Image,
    tree: &mut Tree,
    heaps: &mut HashMap<u64, Vec<(u16, u64, usize)>>,
    d: &Attachment,
) -> Result<(), ScaleError> {
    let what = format!("/{}", d.path);
    let at = tree.address(img, &d.path)?;
    let mut header = Header::read(img, at, &what)?;
    let (i, a) = header
        .attribute("DIMENSION_LIST")
        .ok_or_else(|| layout(format!("{what}: no DIMENSION_LIST placeholder")))?;
    let old = header.body(&header.messages[i]).to_vec();
    let elements = &old[a.data..];
    if elements.len() != 16 * d.scales.len() {
        return Err(layout(format!("{what}: DIMENSION_LIST of another size")));
    }
    let mut data = Vec::with_capacity(elements.len());
    for (axis, scale) in d.scales.iter().enumerate() {
        let e = &elements[16 * axis..16 * axis + 16];
        let (len, coll, index) = (u32_at(e, 0), u64_at(e, 4), u32_at(e, 12));
        if len as usize != REF_BYTES {
            return Err(layout(format!("{what}: axis {axis}'s placeholder length")));
        }
        if let std::collections::hash_map::Entry::Vacant(v) = heaps.entry(coll) {
            v.insert(heap_objects(img, coll)?);
        }
        let &(_, obj, size) = heaps[&coll]
            .iter()
            .find(|(k, _, _)| u32::from(*k) == index)
            .ok_or_else(|| layout(format!("{what}: axis {axis}'s heap object")))?;
        if size != REF_BYTES || img.read_at(obj, REF_BYTES)? != d.tokens[axis].as_bytes() {
            return Err(layout(format!("{what}: axis {axis}'s placeholder text")));
        }
        let target = tree.address(img, scale)?;
        img.write_at(obj, &target.to_le_bytes())?;
        data.extend_from_slice(&1u32.to_le_bytes());
        data.extend_from_slice(&e[4..]);
    }
    let body = attribute_body(&old, &a, &vlen_reference_datatype(), &data);
    if body.len() != old.len() {
        return Err(layout(format!("{what}: DIMENSION_LIST's size changed")));
    }
    header.rewrite(img, i, &body)
}

/// Writes a scale's `REFERENCE_LIST` over its placeholder in `header`: one (dataset, axis)
/// element per use.
fn reference_list(
    img: &mut impl Image,
    tree: &mut Tree,
    header: &mut Header,
    what: &str,
    users: &[(String, u32)],
) -> Result<(), ScaleError> {
    let (i, a) = header
        .attribute("REFERENCE_LIST")
        .ok_or_else(|| layout(format!("{what}: no REFERENCE_LIST placeholder")))?;
    let mut old = header.body(&header.messages[i]).to_vec();
    if old[a.data..] != reference_list_placeholder(users.len())[..] {
        return Err(layout(format!("{what}: REFERENCE_LIST placeholder")));
    }
    let mut data = Vec::with_capacity(users.len() * REFERENCE_LIST_ELEMENT);
    for (path, axis) in users {
        data.extend_from_slice(&tree.address(img, path)?.to_le_bytes());
        data.extend_from_slice(&axis.to_le_bytes());
    }
    // The dataspace counts the elements: one per use.
    if old[a.dataspace] != 2 || old[a.dataspace + 1] != 1 {
        return Err(layout(format!("{what}: REFERENCE_LIST placeholder's rank")));
    }
    let dims_at = a.dataspace + 4;
    let count = (users.len() as u64).to_le_bytes();
    old[dims_at..dims_at + 8].copy_from_slice(&count);
    if old[a.dataspace + 2] & 1 != 0 {
        old[dims_at + 8..dims_at + 16].copy_from_slice(&count);
    }
    let body = attribute_body(&old, &a, &compound_datatype(), &data);
    if body.len() != old.len() {
        return Err(layout(format!("{what}: REFERENCE_LIST's size changed")));
    }
    header.rewrite(img, i, &body)
}

/// Marks a scale's `CLASS` and `NAME` in `header` as null-terminated: fixed-width strings
/// (version 1, class 3) padded with nulls whose last byte is a null, so the same bytes.
fn null_terminate(img: &mut impl Image, header: &mut Header, what: &str) -> Result<(), ScaleError> {
    for name in ["CLASS", "NAME"] {
        let (i, a) = header
            .attribute(name)
            .ok_or_else(|| layout(format!("{what}: no {name}")))?;
        let mut body = header.body(&header.messages[i]).to_vec();
        let (class, bits) = (body[a.datatype], body[a.datatype + 1]);
        let width = u32_at(&body, a.datatype + 4) as usize;
        if class != 0x13 || bits & 0x0F != 1 || body.last() != Some(&0) || width == 0 {
            return Err(layout(format!("{what}: {name} is not a null-padded text")));
        }
        body[a.datatype + 1] = bits & 0xF0;
        header.rewrite(img, i, &body)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookup3_gives_the_published_values() {
        // lookup3.c's driver: hashlittle("", 0, 0) and the "Four score" sentence.
        assert_eq!(lookup3(b""), 0xdead_beef);
        assert_eq!(lookup3(b"Four score and seven years ago"), 0x1777_0551);
    }

    #[test]
    fn the_placeholders_are_as_long_as_the_attributes_they_hold_the_place_of() {
        assert_eq!(vlen_reference_datatype().len(), 16);
        assert_eq!(compound_datatype().len(), 48);
        assert_eq!(
            reference_list_placeholder(3).len() + 12,
            compound_datatype().len() + 3 * REFERENCE_LIST_ELEMENT
        );
    }

    #[test]
    fn a_plan_counts_each_scales_uses_and_gives_distinct_tokens() {
        let mut p = Plan::default();
        let a = p.add("g/a", vec!["g/t".into()]);
        let b = p.add("g/b", vec!["g/t".into(), "g/n".into()]);
        assert_eq!(p.uses("g/t"), 2);
        assert_eq!(p.uses("g/n"), 1);
        assert_eq!(p.scales[0].1, vec![("g/a".into(), 0), ("g/b".into(), 0)]);
        assert!(a.iter().chain(&b).all(|t| t.len() == REF_BYTES));
        assert_ne!(a[0], b[0]);
        assert_ne!(b[0], b[1]);
    }
}
