//! Structured values read from fuzz bytes, and the encoder that writes corpus entries in the same
//! form: a size is one byte (small) or, after a marker byte, any 64-bit value.

/// Reads values from the front of an input; past its end every read is zero.
pub struct Reader<'a>(&'a [u8]);

const WIDE: u8 = 0xff;

impl<'a> Reader<'a> {
    /// Reads from `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Reader(bytes)
    }

    /// One byte.
    pub fn u8(&mut self) -> u8 {
        let (b, rest) = self.0.split_first().map_or((0, &[][..]), |(b, r)| (*b, r));
        self.0 = rest;
        b
    }

    /// A size: `0..=254` from one byte, or a full `u64` after the byte 255.
    pub fn size(&mut self) -> usize {
        match self.u8() {
            WIDE => {
                let mut b = [0u8; 8];
                for x in &mut b {
                    *x = self.u8();
                }
                u64::from_le_bytes(b) as usize
            }
            b => b as usize,
        }
    }

    /// An f32 from its four bytes (any bit pattern: NaN, infinities, subnormals).
    pub fn f32(&mut self) -> f32 {
        f32::from_bits(u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()]))
    }

    /// Whether anything is left.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// Writes corpus entries in [`Reader`]'s form.
#[derive(Default)]
pub struct Writer(pub Vec<u8>);

impl Writer {
    /// One byte.
    pub fn u8(mut self, b: u8) -> Self {
        self.0.push(b);
        self
    }

    /// A size (wide when above 254).
    pub fn size(mut self, n: u64) -> Self {
        if n < WIDE as u64 {
            self.0.push(n as u8);
        } else {
            self.0.push(WIDE);
            self.0.extend(n.to_le_bytes());
        }
        self
    }

    /// An f32.
    pub fn f32(mut self, x: f32) -> Self {
        self.0.extend(x.to_bits().to_le_bytes());
        self
    }
}
