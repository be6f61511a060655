use super::*;

fn dominant(px: [u8; 3], channel: usize) -> bool {
    (0..3).all(|k| k == channel || px[channel] as i32 > px[k] as i32 + 50)
}

fn small_opts() -> BirdEyeOptions {
    BirdEyeOptions { size: 200, extent: Some(Extent { center: [0.0, 0.0], half_side: 10.0 }), ..BirdEyeOptions::default() }
}

#[test]
fn bird_eye_colours_at_known_pixels() {
    // Network frame: picture right = −x, up = z; 10 px per metre, centre (0, 0).
    let pc2 = [[-5.0f32, 0.0, 5.0]]; // view (5, 5) → pixel (150, 50)
    let pc1 = [[-5.0f32, 0.0, -5.0], [0.0, 0.0, 0.0]]; // (150, 150) and (100, 100)
    let flowed = [[5.0f32, 0.0, -5.0], [0.0, 0.0, 0.0]]; // (50, 150), and on top of pc1[1]
    let img = bird_eye_flow(&pc1, &pc2, &flowed, &small_opts()).unwrap();
    assert_eq!((img.width, img.height, img.data.len()), (200, 200, 200 * 200 * 3));
    assert!(dominant(img.pixel(150, 50), 1), "{:?}", img.pixel(150, 50));
    assert!(dominant(img.pixel(150, 150), 2), "{:?}", img.pixel(150, 150));
    assert!(dominant(img.pixel(50, 150), 0), "{:?}", img.pixel(50, 150));
    assert!(dominant(img.pixel(100, 100), 0), "flowed is drawn last: {:?}", img.pixel(100, 100));
    assert_eq!(img.pixel(120, 120), WHITE);
    assert_eq!(img.pixel(15, 15), PC1_COLOR); // legend swatch
    assert_eq!(img.pixel(12, 188), BLACK); // scale bar
    assert!(bird_eye_flow(&pc1, &pc2, &flowed[..1], &small_opts()).is_err());
}

#[test]
fn velodyne_view_puts_forward_up() {
    let opts = BirdEyeOptions { view: TopView::Velodyne, ..small_opts() };
    // Velodyne x forward 5 m, y = −5 (5 m to the right) → view (5, 5) → pixel (150, 50).
    let img = bird_eye_flow(&[[5.0, -5.0, 0.0]], &[], &[[5.0, -5.0, 0.0]], &opts).unwrap();
    assert!(dominant(img.pixel(150, 50), 0));
}

#[test]
fn auto_extent_ignores_a_few_far_points() {
    let mut pts: Vec<[f32; 3]> = (0..1000).map(|i| [(i % 40) as f32 - 20.0, 0.0, (i / 40) as f32 - 12.0]).collect();
    pts.push([0.0, 0.0, 1000.0]);
    let e = bird_eye::auto_extent(&[&pts], TopView::Network, 1.0).unwrap();
    assert!(e.half_side < 25.0 && e.half_side > 18.0, "{e:?}");
}

#[test]
fn trajectory_plot_draws_both_paths() {
    let gt: Vec<[f64; 3]> = (0..=100).map(|i| [0.0, 0.0, i as f64]).collect();
    let est: Vec<[f64; 3]> = (0..=100).map(|i| [0.2 * i as f64, 0.0, i as f64]).collect();
    let opts = TrajectoryOptions { size: 300, ..TrajectoryOptions::default() };
    let img = trajectory_plot(Some(&gt), &est, &opts).unwrap();
    assert_eq!((img.width, img.height), (300, 300));
    // Extent: x 0..20, z 0..100 → centre (10, 50), half 57.5 m; 300/115 px per metre.
    let s = 300.0 / 115.0;
    let px = |x: f64, z: f64| (((x - 10.0 + 57.5) * s).round() as u32, ((50.0 + 57.5 - z) * s).round() as u32);
    let (gx, gy) = px(0.0, 80.0);
    assert_eq!(img.pixel(gx, gy), GT_COLOR);
    let (ex, ey) = px(16.0, 80.0);
    assert_eq!(img.pixel(ex, ey), EST_COLOR);
    assert_eq!(img.pixel(px(8.0, 80.0).0, gy), WHITE);
    assert!(trajectory_plot(None, &[], &opts).is_err());
    trajectory_plot(None, &est[..1], &opts).unwrap();
}

#[test]
fn font_draws_known_glyph() {
    let mut img = Image::new(10, 10, WHITE);
    font::draw_text(&mut img, 1, 1, "1", 1, BLACK);
    // '1' top row is 00100: only column 2; bottom row 01110.
    let row = |y: u32| (1..6).map(|x| img.pixel(x, y) == BLACK).collect::<Vec<_>>();
    assert_eq!(row(1), [false, false, true, false, false]);
    assert_eq!(row(7), [false, true, true, true, false]);
    assert_eq!(font::text_width("10 m", 2), (4 * 6 - 1) * 2);
}

#[test]
fn save_png_is_atomic_and_decodes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("view.png");
    let mut img = Image::new(7, 5, WHITE);
    img.fill_rect(2, 1, 1, 1, PC2_COLOR);
    img.save_png(&path).unwrap();
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, ["view.png"]); // no temp file left behind
    let decoder = png::Decoder::new(std::fs::File::open(&path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height, info.color_type), (7, 5, png::ColorType::Rgb));
    assert_eq!(&buf[..info.buffer_size()], &img.data[..]);
    let bad = dir.path().join("missing-dir").join("x.png");
    let msg = img.save_png(&bad).unwrap_err().to_string();
    assert!(msg.contains("x.png"), "{msg}");
}
