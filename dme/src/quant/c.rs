//! C99 export of a [`QuantizedNetwork`]: a header and a source with one function,
//! `PREFIX_act(set rows and counts..., flat, out)`, that computes exactly what
//! [`QuantizedNetwork::forward`] does. The weights are `const` tables (`PROGMEM` in flash on
//! AVR); each set's rows are streamed through phi one at a time into the pooling
//! accumulators; no floating point, no heap, no recursion, all buffers static.

use super::{IntActivation, QuantDense, QuantizedNetwork, MAX_ROWS};
use crate::error::{Error, Result};
use crate::spec::Pooling;
use std::fmt::Write;

/// What a target can hold; [`QuantizedNetwork::to_c`] refuses networks beyond it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetLimits {
    /// The target's name, for messages.
    pub name: &'static str,
    /// Widest layer input or output (the loops count in `uint8_t` on 8-bit targets).
    pub max_width: usize,
    /// Bytes of flash the constant tables may take.
    pub flash_bytes: usize,
    /// Bytes of RAM the static buffers may take.
    pub ram_bytes: usize,
}

/// A Kilobot's ATmega328P: 28 KB of flash below kilolib's bootloader, of which the tables may
/// take 26 KB (the rest is for code), and 2 KB of SRAM, of which the buffers may take 1 KB
/// (the rest is for the stack and the robot's own program).
pub const ATMEGA328P: TargetLimits =
    TargetLimits { name: "atmega328p", max_width: 255, flash_bytes: 26 * 1024, ram_bytes: 1024 };

/// A PC or any 32-bit microcontroller: no limit but the integer path's own.
pub const HOST: TargetLimits = TargetLimits {
    name: "host",
    max_width: 65_535,
    flash_bytes: usize::MAX,
    ram_bytes: usize::MAX,
};

/// The exported files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CSource {
    /// `PREFIX.h`.
    pub header: String,
    /// `PREFIX.c`.
    pub source: String,
    /// Bytes of the constant tables (weights, biases, multipliers, shifts).
    pub table_bytes: usize,
    /// The same per layer, in the order of [`QuantizedNetwork::layers`].
    pub layer_table_bytes: Vec<(String, usize)>,
    /// Bytes of the static buffers.
    pub buffer_bytes: usize,
}

fn c_name(s: &str) -> String {
    let mut n: String = s
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '_' })
        .collect();
    if n.chars().next().is_none_or(|c| c.is_ascii_digit()) {
        n.insert_str(0, "s_");
    }
    n
}

fn list<T: std::fmt::Display>(xs: impl IntoIterator<Item = T>) -> String {
    let mut out = String::new();
    for (i, x) in xs.into_iter().enumerate() {
        if i > 0 {
            out.push_str(if i % 16 == 0 { ",\n    " } else { ", " });
        }
        write!(out, "{x}").expect("string");
    }
    out
}

/// Bytes of a layer's constant tables in the exported C: int8 weights, int32 biases, and per
/// output (and per negative output of leaky relu) either a 32-bit multiplier with the shift
/// folded in (`req24`) or a 16-bit multiplier and a shift byte.
fn table_bytes(l: &QuantDense, req24: bool) -> usize {
    let mults = l.dout + l.requant_neg.len();
    l.weights.len() + l.dout * 4 + if req24 { mults * 4 } else { mults * 2 + l.dout }
}

/// The shifts for which the exported C folds `2^(24-k)` into a multiplier that stays within 24
/// bits (`M * 2^(24-k) < 2^24` for a 16-bit `M`), so that the shift is by 24: a choice of bytes.
const REQ24_SHIFTS: std::ops::RangeInclusive<u8> = 16..=24;

impl QuantizedNetwork {
    /// The C99 header and source of this network for `target`, its symbols starting with
    /// `prefix` (a C identifier). Errors name the layer and the figure: a layer wider than the
    /// target's loops count, tables beyond its flash, buffers beyond its RAM.
    pub fn to_c(&self, prefix: &str, target: &TargetLimits) -> Result<CSource> {
        let ok = prefix.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && prefix.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok {
            return Err(Error::Input(format!(
                "C prefix {prefix:?}: not a C identifier (a letter, then letters, digits and '_')"
            )));
        }
        for l in self.layers() {
            let w = l.din.max(l.dout);
            if w > target.max_width {
                return Err(Error::Quantize {
                    layer: l.name.clone(),
                    reason: format!(
                        "it is {} x {} wide, beyond the {} of {}",
                        l.dout, l.din, target.max_width, target.name
                    ),
                });
            }
        }
        if self.concat_dim > target.max_width {
            return Err(Error::Quantize {
                layer: "the concatenation".into(),
                reason: format!(
                    "it is {} wide, beyond the {} of {}",
                    self.concat_dim, target.max_width, target.name
                ),
            });
        }
        // 24-bit accumulators on AVR when every layer's bound fits them (cheaper adds)
        let acc24 = self.layers().all(|l| l.max_acc.iter().all(|&a| a < 1 << 23));
        let req24 = acc24
            && self.layers().all(|l| {
                l.requant.iter().chain(&l.requant_neg).all(|r| REQ24_SHIFTS.contains(&r.shift))
            });
        let layer_table_bytes: Vec<(String, usize)> =
            self.layers().map(|l| (l.name.clone(), table_bytes(l, req24))).collect();
        let tables: usize = layer_table_bytes.iter().map(|(_, b)| b).sum();
        if tables > target.flash_bytes {
            let (biggest, biggest_bytes) = layer_table_bytes
                .iter()
                .max_by_key(|(_, b)| *b)
                .expect("a network with tables has layers");
            return Err(Error::Quantize {
                layer: biggest.clone(),
                reason: format!(
                    "the tables take {tables} bytes, beyond the {} of flash of {} ({} takes {} of \
                        them)",
                    target.flash_bytes, target.name, biggest, biggest_bytes
                ),
            });
        }
        let widest = self
            .layers()
            .flat_map(|l| [l.din, l.dout])
            .chain(self.sets.iter().map(|s| s.din))
            .chain(self.flat.iter().map(|f| f.din))
            .chain([self.concat_dim])
            .max()
            .unwrap_or(1);
        let accumulators: usize = self
            .sets
            .iter()
            .map(|s| {
                let sums = s.poolings.iter().any(|p| matches!(p, Pooling::Mean | Pooling::Sum));
                let maxs = s.poolings.contains(&Pooling::Max);
                let mins = s.poolings.contains(&Pooling::Min);
                s.d_phi * (2 * sums as usize + maxs as usize + mins as usize)
            })
            .sum();
        let buffers = 2 * widest + self.concat_dim + accumulators;
        if buffers > target.ram_bytes {
            return Err(Error::Quantize {
                layer: "the buffers".into(),
                reason: format!(
                    "they take {buffers} bytes, beyond the {} of RAM of {}",
                    target.ram_bytes, target.name
                ),
            });
        }
        // the prefix as given: the files are named by it too (PREFIX.h, PREFIX.c)
        let p = prefix.to_string();
        let up = p.to_ascii_uppercase();
        let idx = if widest <= 255 { "uint8_t" } else { "uint16_t" };

        let mut hdr = String::new();
        writeln!(
            hdr,
            "/* {p}.h: an int8 M-embedding network exported by dme {}. */",
            env!("CARGO_PKG_VERSION")
        )
        .unwrap();
        writeln!(hdr, "#ifndef {up}_H\n#define {up}_H\n\n#include <stdint.h>\n").unwrap();
        writeln!(
            hdr,
            "/* Inputs are int8: a real value x is passed as round(x / SCALE), saturated \
            to -127..127. */"
        )
        .unwrap();
        let mut args = Vec::new();
        for s in &self.sets {
            let n = c_name(&s.name);
            let u = n.to_ascii_uppercase();
            writeln!(
                hdr,
                "#define {up}_{u}_DIM {} /* values per row of set input {:?} */",
                s.din, s.name
            )
            .unwrap();
            writeln!(hdr, "#define {up}_{u}_SCALE {:e}", s.in_scale).unwrap();
            args.push(format!("const int8_t *x_{n}, uint8_t n_{n}"));
        }
        if let Some(f) = &self.flat {
            writeln!(hdr, "#define {up}_FLAT_DIM {} /* values of the flat input */", f.din)
                .unwrap();
            writeln!(hdr, "#define {up}_FLAT_SCALE {:e}", f.in_scale).unwrap();
            args.push("const int8_t *flat".into());
        }
        args.push("int8_t *out".into());
        writeln!(hdr, "#define {up}_OUTPUT_DIM {}", self.output_dim).unwrap();
        writeln!(
            hdr,
            "#define {up}_OUTPUT_SCALE {:e} /* the real output is OUTPUT_SCALE * out[i] */",
            self.output_scale
        )
        .unwrap();
        writeln!(hdr, "#define {up}_MAX_ROWS {MAX_ROWS} /* rows per set */\n").unwrap();
        writeln!(
            hdr,
            "/* The network's output for one sample: each set's rows one after the other (n rows \
                of\n   DIM values), then the flat input; writes OUTPUT_DIM values to out. */"
        )
        .unwrap();
        writeln!(hdr, "void {p}_act({});\n\n#endif", args.join(", ")).unwrap();

        let mut c = String::new();
        writeln!(
            c,
            "/* {p}.c: exported by dme {}; integer only, static buffers, no recursion. */",
            env!("CARGO_PKG_VERSION")
        )
        .unwrap();
        writeln!(c, "#include \"{p}.h\"\n").unwrap();
        c.push_str(GLUE);
        let acc = if acc24 { "__int24" } else { "int32_t" };
        writeln!(
            c,
            "typedef {idx} dme_idx;\n#define DME_IDX8 {}\n#define DME_ACC24 {}\n#ifdef \
            __AVR__\ntypedef {acc} dme_acc;\n#else\ntypedef int32_t dme_acc;\n#endif",
            (widest <= 255) as u8,
            acc24 as u8
        )
        .unwrap();
        let (mult, read) = if req24 { ("uint32_t", "DME_I32") } else { ("uint16_t", "DME_U16") };
        writeln!(
            c,
            "#define DME_REQ24 {}\ntypedef {mult} dme_mult;\n#define DME_MULT(p) \
            ((dme_mult){read}(p))\n",
            req24 as u8
        )
        .unwrap();
        // only what the network uses: -Wall -Werror refuses unused static functions
        let layers = self.layers().next().is_some();
        // the general requantisation: dense layers without req24, and requantised poolings
        if (layers && !req24)
            || self.sets.iter().any(|s| s.pool_requant.iter().any(Option::is_some))
        {
            c.push_str(REQUANT);
        }
        if layers && req24 {
            c.push_str(REQUANT24);
        }
        if self.sets.iter().any(|s| s.poolings.contains(&Pooling::Mean)) {
            c.push_str(MEAN);
        }
        if layers {
            c.push_str(DENSE);
        }
        for l in self.layers() {
            let n = c_name(&l.name);
            writeln!(c, "/* {}: {} x {}, {:?} */", l.name, l.dout, l.din, l.act).unwrap();
            writeln!(
                c,
                "static const int8_t {n}_w[{}] DME_ROM = {{\n    {}}};",
                l.weights.len(),
                list(&l.weights)
            )
            .unwrap();
            writeln!(
                c,
                "static const int32_t {n}_b[{}] DME_ROM = {{\n    {}}};",
                l.dout,
                list(&l.bias)
            )
            .unwrap();
            // with req24 the table holds M * 2^(24-k) and there is no shift table
            let folded = |r: &super::Requant| {
                if req24 {
                    (r.multiplier as i64) << (24 - r.shift)
                } else {
                    r.multiplier as i64
                }
            };
            writeln!(
                c,
                "static const dme_mult {n}_m[{}] DME_ROM = {{\n    {}}};",
                l.dout,
                list(l.requant.iter().map(folded))
            )
            .unwrap();
            if !req24 {
                writeln!(
                    c,
                    "static const uint8_t {n}_k[{}] DME_ROM = {{\n    {}}};",
                    l.dout,
                    list(l.requant.iter().map(|r| r.shift))
                )
                .unwrap();
            }
            if l.act == IntActivation::LeakyRelu {
                writeln!(
                    c,
                    "static const dme_mult {n}_mn[{}] DME_ROM = {{\n    {}}};",
                    l.dout,
                    list(l.requant_neg.iter().map(folded))
                )
                .unwrap();
            }
            let act = match l.act {
                IntActivation::Identity => "DME_IDENTITY",
                IntActivation::Relu => "DME_RELU",
                IntActivation::LeakyRelu => "DME_LEAKY",
            };
            let neg =
                if l.act == IntActivation::LeakyRelu { format!("{n}_mn") } else { "0".into() };
            let k = if req24 { "0".to_string() } else { format!("{n}_k") };
            writeln!(
                c,
                "#define {n}(x, y) dense({n}_w, {n}_b, {n}_m, {neg}, {k}, {}, {}, {act}, x, y)\n",
                l.din, l.dout
            )
            .unwrap();
        }
        writeln!(
            c,
            "static int8_t buf_a[{widest}], buf_b[{widest}], concat[{}];",
            self.concat_dim.max(1)
        )
        .unwrap();
        // a chain of layers from buf_a: returns the buffer that holds the result
        let chain = |c: &mut String, layers: &[QuantDense], indent: &str| -> &'static str {
            let (mut from, mut to) = ("buf_a", "buf_b");
            for l in layers {
                writeln!(c, "{indent}{}({from}, {to});", c_name(&l.name)).unwrap();
                std::mem::swap(&mut from, &mut to);
            }
            from
        };
        let mut body = String::new();
        for s in &self.sets {
            let n = c_name(&s.name);
            let d = s.d_phi;
            let sums = s.poolings.iter().any(|p| matches!(p, Pooling::Mean | Pooling::Sum));
            let maxs = s.poolings.contains(&Pooling::Max);
            let mins = s.poolings.contains(&Pooling::Min);
            if sums {
                writeln!(c, "static int16_t {n}_sum[{d}];").unwrap();
            }
            if maxs {
                writeln!(c, "static int8_t {n}_max[{d}];").unwrap();
            }
            if mins {
                writeln!(c, "static int8_t {n}_min[{d}];").unwrap();
            }
            writeln!(body, "    /* set {:?}: phi on every row, pooled as it comes */", s.name)
                .unwrap();
            writeln!(body, "    for (j = 0; j < {d}; j++) {{").unwrap();
            if sums {
                writeln!(body, "        {n}_sum[j] = 0;").unwrap();
            }
            if maxs {
                writeln!(body, "        {n}_max[j] = -127;").unwrap();
            }
            if mins {
                writeln!(body, "        {n}_min[j] = 127;").unwrap();
            }
            writeln!(body, "    }}\n    for (r = 0; r < n_{n}; r++) {{").unwrap();
            writeln!(
                body,
                "        for (j = 0; j < {}; j++) buf_a[j] = x_{n}[(uint16_t)r * {} + j];",
                s.din, s.din
            )
            .unwrap();
            let h = chain(&mut body, &s.layers, "        ");
            writeln!(body, "        for (j = 0; j < {d}; j++) {{\n            int8_t v = {h}[j];")
                .unwrap();
            if sums {
                writeln!(body, "            {n}_sum[j] += v;").unwrap();
            }
            if maxs {
                writeln!(body, "            if (v > {n}_max[j]) {n}_max[j] = v;").unwrap();
            }
            if mins {
                writeln!(body, "            if (v < {n}_min[j]) {n}_min[j] = v;").unwrap();
            }
            writeln!(body, "        }}\n    }}").unwrap();
            for (k, (pool, rq)) in s.poolings.iter().zip(&s.pool_requant).enumerate() {
                let value = match pool {
                    Pooling::Mean => {
                        writeln!(body, "    uint8_t {n}_mean_l = 0;").unwrap();
                        writeln!(
                            body,
                            "    uint16_t {n}_mean_r = n_{n} ? mean_reciprocal(n_{n}, \
                            &{n}_mean_l) : 0;"
                        )
                        .unwrap();
                        format!("mean_of({n}_sum[j], n_{n}, {n}_mean_r, {n}_mean_l)")
                    }
                    Pooling::Max => format!("{n}_max[j]"),
                    Pooling::Min => format!("{n}_min[j]"),
                    Pooling::Sum => format!("{n}_sum[j]"),
                    Pooling::Softmax => unreachable!("refused by quantize"),
                };
                let value = match rq {
                    Some(r) => format!("requant((dme_acc){value}, {}u, {})", r.multiplier, r.shift),
                    None => format!("(int8_t)({value})"),
                };
                writeln!(
                    body,
                    "    for (j = 0; j < {d}; j++) concat[{} + j] = n_{n} ? {value} : 0;",
                    s.col + k * d
                )
                .unwrap();
            }
        }
        if let Some(f) = &self.flat {
            writeln!(
                body,
                "    /* the flat input */\n    for (j = 0; j < {}; j++) buf_a[j] = flat[j];",
                f.din
            )
            .unwrap();
            let h = chain(&mut body, &f.layers, "    ");
            let w = f.layers.last().map_or(f.din, |l| l.dout);
            writeln!(body, "    for (j = 0; j < {w}; j++) concat[{} + j] = {h}[j];", f.col)
                .unwrap();
        }
        writeln!(
            body,
            "    /* the head */\n    for (j = 0; j < {}; j++) buf_a[j] = concat[j];",
            self.concat_dim
        )
        .unwrap();
        let h = chain(&mut body, &self.head, "    ");
        writeln!(body, "    for (j = 0; j < {}; j++) out[j] = {h}[j];", self.output_dim).unwrap();
        writeln!(
            c,
            "\nvoid {p}_act({}) {{\n    dme_idx j;\n    uint8_t r;\n{body}}}",
            args.join(", ")
        )
        .unwrap();
        let c = c.replace(
            "    uint8_t r;\n",
            if self.sets.is_empty() { "" } else { "    uint8_t r;\n" },
        );
        Ok(CSource {
            header: hdr,
            source: c,
            table_bytes: tables,
            layer_table_bytes,
            buffer_bytes: buffers,
        })
    }
}

/// Target glue: weights in flash on AVR.
const GLUE: &str = include_str!("c/glue.c");

/// The integer primitives, each the same as its Rust reference: [`super::Requant::apply`].
const REQUANT: &str = include_str!("c/requant.c");

/// [`super::Requant::apply`] for shifts in [`REQ24_SHIFTS`], the multiplier `M * 2^(24-k)`.
const REQUANT24: &str = include_str!("c/requant24.c");

/// [`super::mean_of`].
const MEAN: &str = include_str!("c/mean.c");

/// [`QuantDense::forward`].
const DENSE: &str = include_str!("c/dense.c");
