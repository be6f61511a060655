//! PointCloud2 decoding on hand-built messages: both encodings, every
//! numeric datatype, padding, byte order, and hostile declarations.

use std::path::Path;

use super::*;

/// A PointCloud2 serializer for the tests (ROS 1 packed, or CDR with alignment).
struct Writer {
    out: Vec<u8>,
    cdr: bool,
    big: bool,
}

impl Writer {
    fn new(encoding: Encoding, big: bool) -> Writer {
        let out = match encoding {
            Encoding::Ros1 => 7u32.to_le_bytes().to_vec(), // header.seq
            Encoding::Cdr => vec![0, if big { 0 } else { 1 }, 0, 0],
        };
        Writer { out, cdr: encoding == Encoding::Cdr, big: big && encoding == Encoding::Cdr }
    }
    fn u32(&mut self, v: u32) {
        while self.cdr && !(self.out.len() - 4).is_multiple_of(4) {
            self.out.push(0);
        }
        self.out.extend(if self.big { v.to_be_bytes() } else { v.to_le_bytes() });
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + self.cdr as u32);
        self.out.extend(s.as_bytes());
        if self.cdr {
            self.out.push(0);
        }
    }
}

struct Spec<'a> {
    height: u32,
    width: u32,
    fields: &'a [(&'a str, u32, u8)],
    big: bool,
    point_step: u32,
    row_step: u32,
    data: &'a [u8],
}

fn serialize(s: &Spec<'_>, encoding: Encoding, big_cdr: bool) -> Vec<u8> {
    let mut w = Writer::new(encoding, big_cdr);
    w.u32(1_700_000_000);
    w.u32(5);
    w.string("velodyne");
    w.u32(s.height);
    w.u32(s.width);
    w.u32(s.fields.len() as u32);
    for &(name, offset, datatype) in s.fields {
        w.string(name);
        w.u32(offset);
        w.out.push(datatype);
        w.u32(1);
    }
    w.out.push(s.big as u8);
    w.u32(s.point_step);
    w.u32(s.row_step);
    w.u32(s.data.len() as u32);
    w.out.extend(s.data);
    w.out.push(1);
    w.out
}

fn name() -> &'static Path {
    Path::new("rec.bag")
}

#[test]
fn decodes_every_datatype_with_padding_and_both_byte_orders() {
    // One 2 x 2 cloud per datatype: x, y, z of that type at offsets 2, 2 + s, 2 + 2s, record padded by 3 bytes,
    // each row by 5 bytes. Values small integers so every type holds them exactly.
    let values = [[1.0f64, -2.0, 3.0], [4.0, 5.0, -6.0], [7.0, 8.0, 9.0], [-10.0, 11.0, 12.0]];
    for datatype in 1u8..=8 {
        let size = datatype_size_for_test(datatype);
        for big in [false, true] {
            let point_step = 2 + 3 * size + 3;
            let row_step = 2 * point_step + 5;
            let mut data = vec![0xAAu8; (2 * row_step) as usize];
            for (i, p) in values.iter().enumerate() {
                let base = (i / 2) * row_step as usize + (i % 2) * point_step as usize;
                for (c, v) in p.iter().enumerate() {
                    let v = if matches!(datatype, 2 | 4 | 6) { v.abs() } else { *v };
                    let bytes = encode(datatype, v, big);
                    let at = base + 2 + c * size as usize;
                    data[at..at + bytes.len()].copy_from_slice(&bytes);
                }
            }
            let fields = [("x", 2, datatype), ("y", 2 + size, datatype), ("z", 2 + 2 * size, datatype)];
            let spec = Spec { height: 2, width: 2, fields: &fields, big, point_step, row_step, data: &data };
            for (encoding, big_cdr) in [(Encoding::Ros1, false), (Encoding::Cdr, false), (Encoding::Cdr, true)] {
                let c = decode_pointcloud2(&serialize(&spec, encoding, big_cdr), encoding, name()).unwrap();
                let want: Vec<[f32; 3]> = values
                    .iter()
                    .map(|p| p.map(|v| if matches!(datatype, 2 | 4 | 6) { v.abs() as f32 } else { v as f32 }))
                    .collect();
                assert_eq!(c.points, want, "datatype {datatype} big {big} {encoding:?}");
                assert_eq!((c.height, c.width, c.frame_id.as_str()), (2, 2, "velodyne"));
                assert_eq!(c.stamp, Stamp { sec: 1_700_000_000, nanosec: 5 });
                assert!(c.intensity.is_none());
            }
        }
    }
}

fn datatype_size_for_test(datatype: u8) -> u32 {
    [1, 1, 2, 2, 4, 4, 4, 8][datatype as usize - 1]
}

fn encode(datatype: u8, v: f64, big: bool) -> Vec<u8> {
    macro_rules! e {
        ($x:expr) => {
            if big {
                $x.to_be_bytes().to_vec()
            } else {
                $x.to_le_bytes().to_vec()
            }
        };
    }
    match datatype {
        1 => e!(v as i8),
        2 => e!(v as u8),
        3 => e!(v as i16),
        4 => e!(v as u16),
        5 => e!(v as i32),
        6 => e!(v as u32),
        7 => e!(v as f32),
        _ => e!(v),
    }
}

fn plain(n: u32) -> (Vec<u8>, [(&'static str, u32, u8); 4]) {
    let data: Vec<u8> = (0..n * 4).flat_map(|i| (i as f32 * 0.5).to_le_bytes()).collect();
    (data, [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7)])
}

#[test]
fn float32_points_and_intensity_are_exact() {
    let (data, fields) = plain(3);
    let spec = Spec { height: 1, width: 3, fields: &fields, big: false, point_step: 16, row_step: 48, data: &data };
    let c = decode_pointcloud2(&serialize(&spec, Encoding::Ros1, false), Encoding::Ros1, name()).unwrap();
    assert_eq!(c.points, vec![[0.0, 0.5, 1.0], [2.0, 2.5, 3.0], [4.0, 4.5, 5.0]]);
    assert_eq!(c.intensity, Some(vec![1.5, 3.5, 5.5]));
    assert!(c.is_dense);
}

fn error_of(spec: &Spec<'_>) -> String {
    let mut messages = Vec::new();
    for encoding in [Encoding::Ros1, Encoding::Cdr] {
        let e = decode_pointcloud2(&serialize(spec, encoding, false), encoding, name()).unwrap_err().to_string();
        assert!(e.starts_with("rec.bag: ") && !e.contains('\n'), "{e}");
        messages.push(e);
    }
    messages.swap_remove(0)
}

#[test]
fn hostile_declarations_are_one_line_errors() {
    let (data, fields) = plain(3);
    let ok = Spec { height: 1, width: 3, fields: &fields, big: false, point_step: 16, row_step: 48, data: &data };
    let e = error_of(&Spec { point_step: 20, ..ok });
    assert!(e.contains("does not fit in row_step"), "{e}");
    let e = error_of(&Spec { point_step: 20, row_step: 60, ..ok });
    assert!(e.contains("data is 48 bytes"), "{e}");
    let past = [("x", 0, 7), ("y", 4, 7), ("z", 14, 7)];
    let e = error_of(&Spec { fields: &past, ..ok });
    assert!(e.contains("field z (offset 14, 4 bytes) ends past point_step 16"), "{e}");
    let e = error_of(&Spec { width: u32::MAX, height: 1000, ..ok });
    assert!(e.contains("more than the supported maximum"), "{e}");
    let e = error_of(&Spec { fields: &fields[..2], ..ok });
    assert!(e.contains("no z field"), "{e}");
    let odd = [("x", 0, 7), ("y", 4, 7), ("z", 8, 9)];
    let e = error_of(&Spec { fields: &odd, ..ok });
    assert!(e.contains("unknown datatype 9"), "{e}");
    // A zero point_step with points: every field ends past it.
    let e = error_of(&Spec { point_step: 0, ..ok });
    assert!(e.contains("ends past point_step 0"), "{e}");
}

#[test]
fn truncated_and_garbage_bytes_never_panic() {
    let (data, fields) = plain(4);
    let spec = Spec { height: 2, width: 2, fields: &fields, big: false, point_step: 16, row_step: 32, data: &data };
    for encoding in [Encoding::Ros1, Encoding::Cdr] {
        let bytes = serialize(&spec, encoding, false);
        assert!(decode_pointcloud2(&bytes, encoding, name()).is_ok());
        // Every prefix that cuts into the data or before it fails cleanly (the trailing is_dense is optional).
        for cut in 0..bytes.len() - 1 {
            let e = decode_pointcloud2(&bytes[..cut], encoding, name()).unwrap_err().to_string();
            assert!(e.starts_with("rec.bag: "), "{e}");
        }
        // Every byte set to 0xFF in turn: an error or a cloud, never a panic.
        for at in 0..bytes.len() {
            let mut b = bytes.clone();
            b[at] = 0xFF;
            let _ = decode_pointcloud2(&b, encoding, name());
        }
    }
    let e = decode_pointcloud2(&[0, 9, 0, 0], Encoding::Cdr, name()).unwrap_err().to_string();
    assert!(e.contains("unsupported CDR encapsulation"), "{e}");
}

#[test]
fn stamps_print_exactly() {
    assert_eq!(Stamp { sec: 1_700_000_000, nanosec: 100_000_000 }.to_string(), "1700000000.100000000");
    assert_eq!(Stamp { sec: -1, nanosec: 500_000_000 }.to_string(), "-0.500000000");
    assert_eq!(Stamp { sec: 0, nanosec: 7 }.to_string(), "0.000000007");
}

#[test]
fn split_storage_files_sort_by_number() {
    let mut v = vec![PathBuf::from("b_10.db3"), PathBuf::from("b_9.db3"), PathBuf::from("b_0.db3")];
    v.sort_by_key(|p| split_key(p));
    assert_eq!(v, [PathBuf::from("b_0.db3"), PathBuf::from("b_9.db3"), PathBuf::from("b_10.db3")]);
}

#[test]
fn mcap_with_ros1_encoded_clouds_reads_through_the_recording() {
    // A plain MCAP as ROS 1's `mcap convert` writes it: message encoding ros1, schema sensor_msgs/PointCloud2.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ros1.mcap");
    let mut w = ::mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
    let schema = w.add_schema("sensor_msgs/PointCloud2", "ros1msg", b"Header header\n...").unwrap();
    let points = w.add_channel(schema, "/points", "ros1", &Default::default()).unwrap();
    let (data, fields) = plain(3);
    let spec = Spec { height: 1, width: 3, fields: &fields, big: false, point_step: 16, row_step: 48, data: &data };
    for k in 0..3u32 {
        let header = ::mcap::records::MessageHeader { channel_id: points, sequence: k, log_time: k as u64, publish_time: 0 };
        w.write_to_known_channel(&header, &serialize(&spec, Encoding::Ros1, false)).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let rec = Recording::open(&path).unwrap();
    assert_eq!(
        rec.topics().unwrap(),
        [TopicInfo { name: "/points".into(), msg_type: "sensor_msgs/PointCloud2".into(), count: 3 }]
    );
    let stamps = rec.clouds("/points").unwrap();
    assert_eq!(stamps, [Stamp { sec: 1_700_000_000, nanosec: 5 }; 3]);
    let clouds: Vec<PointCloud2> = rec.stream("/points", 1).collect::<Result<_>>().unwrap();
    assert_eq!(clouds.len(), 2);
    assert_eq!(clouds[1].points, vec![[0.0, 0.5, 1.0], [2.0, 2.5, 3.0], [4.0, 4.5, 5.0]]);
    let e = rec.clouds("/nope").unwrap_err().to_string();
    assert!(e.contains("no messages on topic /nope; topics: /points (sensor_msgs/PointCloud2, 3 messages)"), "{e}");
}

#[test]
fn a_zstd_bomb_stops_at_the_cap() {
    // 64 MiB of zeros compress to a few KiB: past 1024 times that and a 1 MiB floor.
    let mut enc = zstd::stream::Encoder::new(Vec::new(), 1).unwrap();
    let block = vec![0u8; 1 << 20];
    for _ in 0..64 {
        std::io::Write::write_all(&mut enc, &block).unwrap();
    }
    let bomb = enc.finish().unwrap();
    assert!(bomb.len() < 64 << 10, "{} bytes", bomb.len());
    let e = super::unzstd_capped(&bomb[..], bomb.len() as u64, 1 << 20).unwrap_err();
    let cap = (bomb.len() as u64 * 1024).max(1 << 20);
    assert!(e.starts_with(&format!("zstd: decompresses to more than {cap} bytes")) && !e.contains('\n'), "{e}");
    // Under the cap: the bytes themselves.
    let small = zstd::stream::encode_all(&b"sensor data"[..], 3).unwrap();
    assert_eq!(super::unzstd_capped(&small[..], small.len() as u64, 1 << 20).unwrap(), b"sensor data");
}
