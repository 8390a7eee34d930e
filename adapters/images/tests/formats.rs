//! Image files (docs/spec.md §14.1): round trips of every format and sample type, the readout
//! orientation, every kind of bad file (message asserted), a batch that skips a bad file,
//! and the real TIFFs of tests/data/real.

use std::path::{Path, PathBuf};

use navcal_images::formats::{
    fits, read_batch, read_image, read_image_for, read_raw, tiff::TiffCompression, write_image,
    Format, HeaderCard, HeaderValue, ImageErrorKind, Readout, SampleType, WriteOptions,
};
use navcal_images::Image;

/// A 7 x 5 test pattern with values 0..=max, distinct in every pixel (so a transposed or
/// mirrored read cannot pass).
fn pattern(max: f32, signed: bool) -> Image {
    let (w, h) = (7, 5);
    let n = (w * h) as f32;
    let px = (0..w * h)
        .map(|i| {
            let v = (i as f32 * max / (n - 1.0)).round();
            if signed {
                v - (max / 2.0).round()
            } else {
                v
            }
        })
        .collect();
    Image::new(w, h, px).unwrap()
}

fn write_read(dir: &Path, name: &str, img: &Image, format: Format, opts: &WriteOptions) -> Image {
    let p = dir.join(name);
    write_image(&p, img, format, opts).unwrap();
    read_raw(&p).unwrap()
}

#[test]
fn fits_round_trip_of_every_bitpix() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (SampleType::U8, pattern(255.0, false)),
        (SampleType::U16, pattern(65535.0, false)),
        (SampleType::I16, pattern(65534.0, true)),
        (SampleType::I32, pattern(16_000_000.0, true)),
        (
            SampleType::F32,
            Image::new(3, 2, vec![-1.5, 0.0, 1.0e-7, 3.25e9, -7.0, 0.125]).unwrap(),
        ),
        (
            SampleType::F64,
            Image::new(3, 2, vec![-1.5, 0.0, 1.0e-7, 3.25e9, -7.0, 0.125]).unwrap(),
        ),
    ];
    for (sample, img) in cases {
        let back = write_read(
            dir.path(),
            &format!("{sample:?}.fits"),
            &img,
            Format::Fits,
            &WriteOptions::new(sample),
        );
        assert_eq!(back, img, "{sample:?}");
    }
}

#[test]
fn fits_file_is_whole_blocks_with_header_keywords() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("h.fits");
    let mut opts = WriteOptions::new(SampleType::U16);
    opts.fits_header = vec![
        HeaderCard::new("EXPTIME", HeaderValue::Float(0.5), "s"),
        HeaderCard::new("OBJECT", HeaderValue::Text("field 3".into()), ""),
    ];
    write_image(&p, &pattern(1000.0, false), Format::Fits, &opts).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!(bytes.len() % 2880, 0);
    // 7 x 5 x 2 bytes fit one data block after one header block.
    assert_eq!(bytes.len(), 2 * 2880);
    let h = fits::header_values(&bytes);
    let get = |k: &str| h.iter().find(|(key, _)| key == k).map(|(_, v)| v.clone());
    assert_eq!(get("NAXIS1").as_deref(), Some("7"));
    assert_eq!(get("NAXIS2").as_deref(), Some("5"));
    assert_eq!(get("BZERO").as_deref(), Some("32768.0"));
    assert_eq!(get("EXPTIME").as_deref(), Some("0.5"));
    assert_eq!(get("OBJECT").as_deref(), Some("field 3"));
}

/// A FITS file written by hand: a data-less primary HDU, then a BINTABLE-like extension to
/// skip, then an IMAGE extension with BSCALE/BZERO.
#[test]
fn fits_image_extension_with_bscale_bzero() {
    fn block(cards: &[&str]) -> Vec<u8> {
        let mut b: Vec<u8> = cards
            .iter()
            .chain(std::iter::once(&"END"))
            .flat_map(|c| format!("{c:<80}").into_bytes())
            .collect();
        b.resize(b.len().div_ceil(2880) * 2880, b' ');
        b
    }
    let mut f = block(&[
        "SIMPLE  =                    T",
        "BITPIX  =                    8",
        "NAXIS   =                    0",
        "EXTEND  =                    T",
    ]);
    f.extend(block(&[
        "XTENSION= 'TABLE   '",
        "BITPIX  =                    8",
        "NAXIS   =                    2",
        "NAXIS1  =                   10",
        "NAXIS2  =                    3",
        "PCOUNT  =                    0",
        "GCOUNT  =                    1",
    ]));
    f.extend(vec![b'x'; 2880]);
    f.extend(block(&[
        "XTENSION= 'IMAGE   '",
        "BITPIX  =                   16",
        "NAXIS   =                    2",
        "NAXIS1  =                    3",
        "NAXIS2  =                    2",
        "PCOUNT  =                    0",
        "GCOUNT  =                    1",
        "BSCALE  =                  0.5",
        "BZERO   =                100.0",
    ]));
    let mut data: Vec<u8> = [0i16, 2, 4, -2, 10, 20]
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    data.resize(2880, 0);
    f.extend(data);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ext.fits");
    std::fs::write(&p, f).unwrap();
    let img = read_raw(&p).unwrap();
    assert_eq!((img.width(), img.height()), (3, 2));
    assert_eq!(img.pixels(), &[100.0, 101.0, 102.0, 99.0, 105.0, 110.0]);
}

#[test]
fn tiff_round_trip_of_every_depth_and_compression() {
    let dir = tempfile::tempdir().unwrap();
    for (sample, max) in [(SampleType::U8, 255.0), (SampleType::U16, 65535.0)] {
        for c in [
            TiffCompression::None,
            TiffCompression::Lzw,
            TiffCompression::Deflate,
            TiffCompression::PackBits,
        ] {
            let img = pattern(max, false);
            let mut opts = WriteOptions::new(sample);
            opts.tiff_compression = c;
            let back = write_read(
                dir.path(),
                &format!("{sample:?}{c:?}.tif"),
                &img,
                Format::Tiff,
                &opts,
            );
            assert_eq!(back, img, "{sample:?} {c:?}");
        }
    }
}

#[test]
fn png_round_trip_of_every_depth() {
    let dir = tempfile::tempdir().unwrap();
    for (sample, max) in [(SampleType::U8, 255.0), (SampleType::U16, 65535.0)] {
        let img = pattern(max, false);
        let back = write_read(
            dir.path(),
            &format!("{sample:?}.png"),
            &img,
            Format::Png,
            &WriteOptions::new(sample),
        );
        assert_eq!(back, img, "{sample:?}");
    }
}

#[test]
fn format_is_recognised_by_magic_bytes_not_extension() {
    let dir = tempfile::tempdir().unwrap();
    let img = pattern(255.0, false);
    for f in Format::ALL {
        // A misleading extension: the reader goes by content.
        let p = dir.path().join(format!("x_{}.img", f.name()));
        write_image(&p, &img, f, &WriteOptions::new(SampleType::U8)).unwrap();
        assert_eq!(read_raw(&p).unwrap(), img, "{f:?}");
        let head = std::fs::read(&p).unwrap();
        assert_eq!(Format::from_magic(&head), Some(f));
    }
    assert_eq!(
        Format::from_extension(Path::new("a/b.FITS")),
        Some(Format::Fits)
    );
    assert_eq!(
        Format::from_extension(Path::new("a.tif")),
        Some(Format::Tiff)
    );
    assert_eq!(Format::from_extension(Path::new("a.csv")), None);
    assert_eq!(
        Format::from_extension(Path::new("a.JPEG")),
        Some(Format::Jpeg)
    );
    assert_eq!(
        Format::from_magic(&[0xFF, 0xD8, 0xFF, 0xE0]),
        Some(Format::Jpeg)
    );
    let mut bmp = b"BM".to_vec();
    bmp.extend_from_slice(&[0; 12]);
    bmp.extend_from_slice(&124u32.to_le_bytes());
    assert_eq!(Format::from_magic(&bmp), Some(Format::Bmp));
    // Two letters are not a BMP: a text starting with "BM" is not an image.
    assert_eq!(Format::from_magic(b"BMW,Audi,Volvo\n1,2,3\n"), None);
}

#[test]
fn readout_orientation_is_applied_on_read() {
    let dir = tempfile::tempdir().unwrap();
    let img = pattern(255.0, false); // 7 x 5
    let p = dir.path().join("o.png");
    write_image(&p, &img, Format::Png, &WriteOptions::new(SampleType::U8)).unwrap();
    let at = |im: &Image, s, l| im.get(s, l).unwrap();
    let fs = read_image(
        &p,
        Readout {
            flip_s: true,
            ..Readout::default()
        },
    )
    .unwrap();
    assert_eq!(at(&fs, 0, 0), at(&img, 6, 0));
    assert_eq!(at(&fs, 2, 3), at(&img, 4, 3));
    let fl = read_image(
        &p,
        Readout {
            flip_l: true,
            ..Readout::default()
        },
    )
    .unwrap();
    assert_eq!(at(&fl, 1, 0), at(&img, 1, 4));
    let t = read_image(
        &p,
        Readout {
            transpose: true,
            ..Readout::default()
        },
    )
    .unwrap();
    assert_eq!((t.width(), t.height()), (5, 7));
    assert_eq!(at(&t, 4, 6), at(&img, 6, 4));
    assert_eq!(at(&t, 1, 2), at(&img, 2, 1));
    // The detector size is checked after the orientation.
    assert!(read_image_for(
        &p,
        Readout {
            transpose: true,
            ..Readout::default()
        },
        5,
        7
    )
    .is_ok());
    let e = read_image_for(&p, Readout::default(), 5, 7).unwrap_err();
    assert!(e.to_string().contains("wrong size: 7 x 5 pixels"), "{e}");
    assert!(e.to_string().contains("o.png"), "{e}");
}

#[test]
fn readout_keys_of_the_camera_file() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(real("camera.toml")).unwrap();
    let with = text.replace(
        "pixel_pitch_mm = 0.0069",
        "pixel_pitch_mm = 0.0069\nflip_l = true\ntranspose = true",
    );
    let p = dir.path().join("cam.toml");
    std::fs::write(&p, &with).unwrap();
    let cam = navcal_io::camera_file::CameraFile::read(&p).unwrap();
    assert_eq!(
        cam.readout,
        Readout {
            flip_s: false,
            flip_l: true,
            transpose: true
        }
    );
    // Written back only when set, and read back equal.
    let out = cam.to_toml_string().unwrap();
    assert!(
        out.contains("flip_l = true\ntranspose = true\n") && !out.contains("flip_s"),
        "{out}"
    );
    let plain = navcal_io::camera_file::CameraFile::read(real("camera.toml")).unwrap();
    assert_eq!(plain.readout, Readout::default());
    let bad = text.replace(
        "pixel_pitch_mm = 0.0069",
        "pixel_pitch_mm = 0.0069\nflip = true",
    );
    std::fs::write(&p, bad).unwrap();
    let e = navcal_io::camera_file::CameraFile::read(&p)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown field `flip`") && e.contains("flip_s"),
        "{e}"
    );
}

fn write_bytes(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn err_of(p: &Path) -> String {
    let e = read_raw(p).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains(&p.display().to_string()),
        "names the file: {msg}"
    );
    msg
}

#[test]
fn bad_files_get_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let img = pattern(65535.0, false);
    let encoded = |f: Format| {
        let p = d.join(format!("good.{}", f.extension()));
        write_image(&p, &img, f, &WriteOptions::new(SampleType::U16)).unwrap();
        std::fs::read(p).unwrap()
    };

    // Not an image.
    let m = err_of(&write_bytes(
        d,
        "notes.fits",
        b"image,file,q0\n0,a.fits,1\n",
    ));
    assert!(m.contains("not an image file"), "{m}");
    let m = err_of(&write_bytes(d, "empty.png", b""));
    assert!(m.contains("not an image file"), "{m}");
    let e = read_raw(d.join("missing.tiff")).unwrap_err();
    assert!(matches!(e.kind, ImageErrorKind::Io(_)) && e.to_string().contains("missing.tiff"));

    // Truncated, each format.
    let fits = encoded(Format::Fits);
    let m = err_of(&write_bytes(d, "cut.fits", &fits[..2880 + 20]));
    assert!(
        m.contains("truncated") && m.contains("7 x 5 pixels of BITPIX 16"),
        "{m}"
    );
    let m = err_of(&write_bytes(d, "cut_header.fits", &fits[..400]));
    assert!(m.contains("truncated") && m.contains("no END card"), "{m}");
    for f in [Format::Tiff, Format::Png] {
        let b = encoded(f);
        let m = err_of(&write_bytes(
            d,
            &format!("cut.{}", f.extension()),
            &b[..b.len() / 2],
        ));
        assert!(
            m.contains("truncated") || m.contains("malformed"),
            "{f:?}: {m}"
        );
    }

    // Wrong size for the header: NAXIS1 claims more columns than the data holds.
    let mut big = fits.clone();
    let text = String::from_utf8_lossy(&big[..2880]).to_string();
    let at = text.find("NAXIS1").unwrap();
    big[at..at + 30].copy_from_slice(format!("{:<8}= {:>20}", "NAXIS1", 4000).as_bytes());
    let m = err_of(&write_bytes(d, "wide.fits", &big));
    assert!(
        m.contains("4000 x 5 pixels") && m.contains("truncated"),
        "{m}"
    );

    // Axes whose product overflows are an error, not a panic.
    let mut huge = fits.clone();
    let at2 = text.find("NAXIS2").unwrap();
    huge[at..at + 30].copy_from_slice(format!("{:<8}= {:>20}", "NAXIS1", i64::MAX).as_bytes());
    huge[at2..at2 + 30].copy_from_slice(format!("{:<8}= {:>20}", "NAXIS2", i64::MAX).as_bytes());
    let m = err_of(&write_bytes(d, "huge.fits", &huge));
    assert!(m.contains("overflows"), "{m}");

    // Unsupported BITPIX.
    let mut b = fits.clone();
    let at = text.find("BITPIX").unwrap();
    b[at..at + 30].copy_from_slice(format!("{:<8}= {:>20}", "BITPIX", 12).as_bytes());
    let m = err_of(&write_bytes(d, "bitpix12.fits", &b));
    assert!(m.contains("unsupported: BITPIX = 12"), "{m}");
    let mut b = fits.clone();
    b[at..at + 30].copy_from_slice(format!("{:<8}= {:>20}", "BITPIX", 64).as_bytes());
    let m = err_of(&write_bytes(d, "bitpix64.fits", &b));
    assert!(m.contains("unsupported: BITPIX = 64"), "{m}");

    // Colour TIFF and PNG are read as the sum of their channels (docs/spec.md §14.1).
    let rgb: Vec<u8> = (0..7 * 5 * 3).map(|i| i as u8).collect();
    let sums: Vec<f32> = rgb
        .chunks(3)
        .map(|c| c.iter().map(|&v| v as f32).sum())
        .collect();
    let mut t = std::io::Cursor::new(Vec::new());
    tiff::encoder::TiffEncoder::new(&mut t)
        .unwrap()
        .write_image::<tiff::encoder::colortype::RGB8>(7, 5, &rgb)
        .unwrap();
    let back = read_raw(write_bytes(d, "rgb.tiff", &t.into_inner())).unwrap();
    assert_eq!(back.pixels(), &sums[..]);
    let mut p = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut p, 7, 5);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&rgb).unwrap();
    }
    let back = read_raw(write_bytes(d, "rgb.png", &p)).unwrap();
    assert_eq!(back.pixels(), &sums[..]);
    // A BMP or JPEG header alone: recognised, and an error naming the file.
    let m = err_of(&write_bytes(d, "cut.jpg", &[0xFF, 0xD8, 0xFF, 0xE0, 0, 16]));
    assert!(
        m.contains("JPEG") && (m.contains("truncated") || m.contains("malformed")),
        "{m}"
    );
    let mut bmp = b"BM".to_vec();
    bmp.extend_from_slice(&[0; 12]);
    bmp.extend_from_slice(&40u32.to_le_bytes());
    let m = err_of(&write_bytes(d, "cut.bmp", &bmp));
    assert!(
        m.contains("BMP") && (m.contains("truncated") || m.contains("malformed")),
        "{m}"
    );
    // JPEG and BMP are read, not written.
    let e = write_image(
        d.join("x.jpg"),
        &img,
        Format::Jpeg,
        &WriteOptions::new(SampleType::U8),
    )
    .unwrap_err();
    assert!(e.to_string().contains("writes FITS, TIFF and PNG"), "{e}");

    // Writing a sample type a format cannot hold is an error, not a silent conversion.
    let e = write_image(
        d.join("f.png"),
        &img,
        Format::Png,
        &WriteOptions::new(SampleType::F32),
    )
    .unwrap_err();
    assert!(e.to_string().contains("PNG output of F32"), "{e}");
}

#[test]
fn a_batch_reports_and_skips_a_bad_file() {
    let dir = tempfile::tempdir().unwrap();
    let img = pattern(255.0, false);
    let good1 = dir.path().join("a.png");
    let good2 = dir.path().join("c.fits");
    write_image(
        &good1,
        &img,
        Format::Png,
        &WriteOptions::new(SampleType::U8),
    )
    .unwrap();
    write_image(
        &good2,
        &img,
        Format::Fits,
        &WriteOptions::new(SampleType::U8),
    )
    .unwrap();
    let bad = write_bytes(dir.path(), "b.tiff", b"II*\0garbage");
    let (mut seen, mut errors) = (Vec::new(), Vec::new());
    let n = read_batch(
        &[good1.clone(), bad, good2.clone()],
        Readout::default(),
        |p, im| seen.push((p.to_path_buf(), im.width())),
        |e| errors.push(e.to_string()),
    );
    assert_eq!(n, 2);
    assert_eq!(seen, vec![(good1, 7), (good2, 7)]);
    assert_eq!(errors.len(), 1);
    assert!(errors[0].contains("b.tiff"), "{}", errors[0]);
}

fn real(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/real")
        .join(name)
}

#[test]
fn the_real_tiffs_read_as_1024_by_768_16_bit() {
    for name in ["Alt40_Azi-135.tiff", "Alt60_Azi-135.tiff"] {
        let img = read_image_for(real(name), Readout::default(), 1024, 768).unwrap();
        let px = img.pixels();
        let max = px.iter().cloned().fold(f32::MIN, f32::max);
        let mut sorted = px.to_vec();
        sorted.sort_by(f32::total_cmp);
        let median = sorted[sorted.len() / 2];
        // 16-bit data: integers, some above 8 bits; a night sky: the median is far below
        // the brightest (star) pixels.
        assert!(px
            .iter()
            .all(|v| v.fract() == 0.0 && (0.0..=65535.0).contains(v)));
        assert!(max > 255.0, "{name}: max {max}");
        assert!(max > 4.0 * median, "{name}: max {max}, median {median}");
        eprintln!("{name}: median {median}, max {max}");
    }
}
