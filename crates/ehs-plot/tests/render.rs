//! Rendering plots to PNG and SVG files: content, sizes, and refused inputs.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ehs_plot::{Panel, PlotError, Series, render};

/// A fresh, empty directory for one test under cargo's per-target temp dir.
fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("ehs-plot")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn panel<'a>(title: &'a str, series: Vec<Series<'a>>) -> Panel<'a> {
    Panel {
        title,
        x_label: "time [s]",
        y_label: "value",
        series,
    }
}

/// Width and height from the IHDR chunk, after checking the PNG signature.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR", "first chunk");
    let be = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap());
    (be(16), be(20))
}

/// Decoded RGB pixels, row-major.
fn png_pixels(bytes: &[u8]) -> (u32, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(bytes);
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let pixels = buf[..info.buffer_size()]
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width, pixels)
}

fn count(pixels: &[[u8; 3]], pred: impl Fn(&[u8; 3]) -> bool) -> usize {
    pixels.iter().filter(|p| pred(p)).count()
}

#[test]
fn two_panel_plot_writes_matching_png_and_svg() {
    let dir = out_dir("two_panel");
    let t: Vec<f64> = (0..500).map(|i| f64::from(i) * 0.01).collect();
    let pos: Vec<f64> = t.iter().map(|t| (t * 3.0).sin()).collect();
    let cmd: Vec<f64> = t.iter().map(|t| (t * 3.0).cos()).collect();
    let pressure: Vec<f64> = t.iter().map(|t| 80.0 + 20.0 * t).collect();
    let panels = [
        panel(
            "Hip angle",
            vec![
                Series {
                    label: "measured angle",
                    x: &t,
                    y: &pos,
                },
                Series {
                    label: "commanded angle",
                    x: &t,
                    y: &cmd,
                },
            ],
        ),
        panel(
            "Supply pressure",
            vec![Series {
                label: "pressure <bar> & co",
                x: &t,
                y: &pressure,
            }],
        ),
    ];
    let stem = dir.join("run.v1");
    render(&panels, &stem, (900, 700)).unwrap();

    let png = std::fs::read(dir.join("run.v1.png")).unwrap();
    assert_eq!(png_size(&png), (900, 700));
    let (width, pixels) = png_pixels(&png);
    assert_eq!((width, pixels.len()), (900, 900 * 700));
    let white = count(&pixels, |p| *p == [255, 255, 255]);
    assert!(white < pixels.len() * 97 / 100, "PNG is nearly blank");
    // Each series is drawn in its own palette colour.
    for color in [[31, 119, 180], [255, 127, 14]] {
        assert!(count(&pixels, |p| *p == color) > 200, "{color:?} missing");
    }
    // The caption band above the first chart holds nothing but the title text.
    let band = &pixels[..900 * 30];
    assert!(
        count(band, |p| p.iter().all(|&c| c < 80)) > 50,
        "no title text rendered"
    );

    let svg = std::fs::read_to_string(dir.join("run.v1.svg")).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
    assert!(svg.contains(r#"width="900""#) && svg.contains(r#"height="700""#));
    for text in [
        "Hip angle",
        "Supply pressure",
        "measured angle",
        "commanded angle",
        "pressure &lt;bar&gt; &amp; co",
        "time [s]",
    ] {
        assert!(
            svg.contains(&format!(">\n{text}\n<")),
            "SVG lacks text {text:?}"
        );
    }
}

#[test]
fn degenerate_inputs_render_without_panicking() {
    let dir = out_dir("degenerate");
    let nan = [f64::NAN, f64::NAN];
    let mixed_x = [0.0, 1.0, f64::INFINITY, 3.0, 4.0, 5.0];
    let mixed_y = [1.0, f64::NAN, 2.0, 3.0, f64::NEG_INFINITY, 7.0];
    let constant = [2.5; 50];
    let index: Vec<f64> = (0..50).map(f64::from).collect();
    let huge = [f64::MIN, f64::MAX];
    let panels = [
        panel(
            "NaN, empty and gaps",
            vec![
                Series {
                    label: "all NaN",
                    x: &nan,
                    y: &nan,
                },
                Series {
                    label: "empty",
                    x: &[],
                    y: &[],
                },
                Series {
                    label: "gaps",
                    x: &mixed_x,
                    y: &mixed_y,
                },
            ],
        ),
        panel(
            "",
            vec![Series {
                label: "",
                x: &index,
                y: &constant,
            }],
        ),
        panel(
            "single point",
            vec![Series {
                label: "one",
                x: &[3.0],
                y: &[3.0],
            }],
        ),
        panel("no series", vec![]),
        panel(
            "full f64 range",
            vec![Series {
                label: "extremes",
                x: &huge,
                y: &huge,
            }],
        ),
    ];
    render(&panels, &dir.join("degenerate"), (800, 1200)).unwrap();
    let png = std::fs::read(dir.join("degenerate.png")).unwrap();
    assert_eq!(png_size(&png), (800, 1200));
    let svg = std::fs::read_to_string(dir.join("degenerate.svg")).unwrap();
    // Series without a drawable point still appear in the legend.
    assert!(svg.contains(">\nall NaN\n<") && svg.contains(">\nempty\n<"));
}

#[test]
fn mismatched_lengths_are_an_error_and_write_nothing() {
    let dir = out_dir("mismatch");
    let panels = [panel(
        "p",
        vec![Series {
            label: "short y",
            x: &[0.0, 1.0, 2.0],
            y: &[0.0, 1.0],
        }],
    )];
    let err = render(&panels, &dir.join("m"), (800, 600)).unwrap_err();
    assert!(
        matches!(
            err,
            PlotError::LengthMismatch {
                x_len: 3,
                y_len: 2,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(
        err.to_string(),
        "series 'short y' in panel 'p' has 3 x values but 2 y values"
    );
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
}

#[test]
fn unwritable_path_error_names_the_file() {
    let dir = out_dir("unwritable");
    let stem = dir.join("missing-dir").join("x");
    let panels = [panel(
        "p",
        vec![Series {
            label: "s",
            x: &[0.0, 1.0],
            y: &[0.0, 1.0],
        }],
    )];
    let err = render(&panels, &stem, (800, 600)).unwrap_err();
    assert!(matches!(err, PlotError::Write { .. }), "{err:?}");
    let expected = format!(
        "cannot write plot {}: ",
        dir.join("missing-dir").join("x.png").display()
    );
    let message = err.to_string();
    assert!(message.starts_with(&expected), "{message}");
    assert!(message.contains("No such file or directory"), "{message}");
}

#[test]
fn invalid_requests_are_errors() {
    let dir = out_dir("invalid");
    let one = [panel("p", vec![])];
    assert!(matches!(
        render(&[], &dir.join("a"), (800, 600)),
        Err(PlotError::NoPanels)
    ));
    assert!(matches!(
        render(&one, &dir.join("a"), (0, 0)),
        Err(PlotError::InvalidSize { .. })
    ));
    assert!(matches!(
        render(&one, Path::new(""), (800, 600)),
        Err(PlotError::InvalidStem { .. })
    ));
}

#[test]
fn smallest_accepted_size_renders() {
    let dir = out_dir("smallest");
    let x = [0.0, 1.0, 2.0];
    let y = [-1e-9, 0.0, 1e-9];
    let series = || {
        vec![Series {
            label: "a rather long legend label for a small plot",
            x: &x,
            y: &y,
        }]
    };
    let panels = [
        Panel {
            title: "a title much longer than the narrow plot is wide",
            x_label: "x axis description that is also far too long",
            y_label: "y axis description that is also far too long",
            series: series(),
        },
        panel("second", series()),
    ];
    let size = (ehs_plot::MIN_WIDTH_PX, 2 * ehs_plot::MIN_PANEL_HEIGHT_PX);
    render(&panels, &dir.join("small"), size).unwrap();
    assert_eq!(
        png_size(&std::fs::read(dir.join("small.png")).unwrap()),
        size
    );
}

#[test]
fn large_series_is_decimated_and_keeps_peaks() {
    let dir = out_dir("large");
    let n = 100_000;
    let x: Vec<f64> = (0..n).map(|i| f64::from(i) * 1e-3).collect();
    let mut y: Vec<f64> = x.iter().map(|t| (t * 40.0).sin()).collect();
    y[54_321] = 25.0; // one-sample spike that must stay visible
    let panels = [panel(
        "100k samples",
        vec![Series {
            label: "signal",
            x: &x,
            y: &y,
        }],
    )];
    let started = Instant::now();
    render(&panels, &dir.join("large"), (1200, 500)).unwrap();
    let elapsed = started.elapsed();
    eprintln!("100k-point render took {elapsed:?}");
    // Tens of ms in release, a few hundred in debug; undecimated drawing takes far longer.
    assert!(elapsed < Duration::from_secs(5), "took {elapsed:?}");

    let svg = std::fs::read_to_string(dir.join("large.svg")).unwrap();
    // 100k undecimated points would take well over 1 MB of SVG coordinates.
    assert!(svg.len() < 200_000, "SVG is {} bytes", svg.len());
    let png = std::fs::read(dir.join("large.png")).unwrap();
    let (width, pixels) = png_pixels(&png);
    let blue = |p: &[u8; 3]| *p == [31, 119, 180];
    // The spike reaches far above the ±1 band: the line colour must appear in the top rows
    // of the plotting area (below the caption, above the sine band, left of the legend).
    let spike_pixels = (60..120)
        .flat_map(|row| &pixels[(row * width) as usize..][..800])
        .filter(|p| blue(p))
        .count();
    assert!(spike_pixels > 0, "spike lost by decimation");
}
