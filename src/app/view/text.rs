//! On-screen text: lines of ASCII drawn with the public-domain 8x8 bitmap font of the
//! `font8x8` crate into an RGBA image, which the window uploads as a texture and blends over
//! the ray-cast image (the status line and the key-list screen).

/// Glyph cell: 8 x 8 pixels, lines 10 pixels apart, 4 pixels of padding around the block.
pub const GLYPH: u32 = 8;
pub const LINE: u32 = 10;
pub const PAD: u32 = 4;

/// An RGBA8 image, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TextImage {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

/// The glyph rows of `c` (bit x of row y set: pixel (x, y) lit); '?' outside ASCII.
pub fn glyph(c: char) -> [u8; 8] {
    let k = if c.is_ascii() {
        c as usize
    } else {
        '?' as usize
    };
    font8x8::legacy::BASIC_LEGACY[k]
}

/// Draw `lines` (text, colour) on a `bg` block sized to the longest line.
pub fn render(lines: &[(String, [u8; 4])], bg: [u8; 4]) -> TextImage {
    let cols = lines
        .iter()
        .map(|(t, _)| t.chars().count())
        .max()
        .unwrap_or(0) as u32;
    let width = cols * GLYPH + 2 * PAD;
    let height = lines.len() as u32 * LINE + 2 * PAD - (LINE - GLYPH);
    let mut rgba = Vec::with_capacity((width * height * 4) as usize);
    for _ in 0..width * height {
        rgba.extend_from_slice(&bg);
    }
    for (row, (text, colour)) in lines.iter().enumerate() {
        for (col, c) in text.chars().enumerate() {
            let g = glyph(c);
            for (y, bits) in g.iter().enumerate() {
                for x in 0..GLYPH {
                    if bits & (1 << x) != 0 {
                        let px = PAD + col as u32 * GLYPH + x;
                        let py = PAD + row as u32 * LINE + y as u32;
                        let k = ((py * width + px) * 4) as usize;
                        rgba[k..k + 4].copy_from_slice(colour);
                    }
                }
            }
        }
    }
    TextImage {
        width,
        height,
        rgba,
    }
}

/// Break each line at `sep` boundaries so that none is longer than `cols` characters where
/// that can be done (a single piece longer than `cols` is cut).
pub fn wrap(lines: &[(String, [u8; 4])], cols: usize, sep: &str) -> Vec<(String, [u8; 4])> {
    let cols = cols.max(8);
    let mut out = vec![];
    for (line, colour) in lines {
        let mut cur = String::new();
        for piece in line.split(sep) {
            let piece: String = piece.chars().take(cols).collect();
            if cur.is_empty() {
                cur = piece;
            } else if cur.chars().count() + sep.len() + piece.chars().count() <= cols {
                cur.push_str(sep);
                cur.push_str(&piece);
            } else {
                out.push((std::mem::take(&mut cur), *colour));
                cur = piece;
            }
        }
        out.push((cur, *colour));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_breaks_at_separators() {
        let c = [1, 2, 3, 4];
        let l = vec![("aaaa | bbbb | cccc".to_string(), c), ("d".to_string(), c)];
        let w = wrap(&l, 11, " | ");
        let t: Vec<&str> = w.iter().map(|(s, _)| s.as_str()).collect();
        assert_eq!(t, vec!["aaaa | bbbb", "cccc", "d"]);
        assert_eq!(wrap(&l, 100, " | ")[0].0, l[0].0);
        let long = vec![("x".repeat(30), c)];
        assert_eq!(wrap(&long, 10, " | ")[0].0.len(), 10);
    }

    #[test]
    fn block_is_sized_to_the_text_and_lights_glyph_pixels() {
        let white = [255, 255, 255, 255];
        let bg = [0, 0, 0, 128];
        let img = render(&[("AB".into(), white), ("c".into(), white)], bg);
        assert_eq!(img.width, 2 * GLYPH + 2 * PAD);
        assert_eq!(img.height, 2 * LINE + 2 * PAD - 2);
        assert_eq!(img.rgba.len(), (img.width * img.height * 4) as usize);
        let lit = img.rgba.chunks(4).filter(|p| *p == white).count();
        let want: u32 = ['A', 'B', 'c']
            .iter()
            .map(|&c| glyph(c).iter().map(|r| r.count_ones()).sum::<u32>())
            .sum();
        assert_eq!(lit as u32, want);
        assert!(want > 20);
        // The padding stays background.
        assert_eq!(&img.rgba[0..4], &bg);
        // A space draws nothing; non-ASCII falls back to '?'.
        assert_eq!(glyph(' '), [0; 8]);
        assert_eq!(glyph('\u{b0}'), glyph('?'));
    }
}
