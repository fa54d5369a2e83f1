//! `flowtwin serve`'s Modbus TCP server read by tokio-modbus's client and by raw requests while a
//! simulated conveyor runs, checked against the MQTT message of the same period; bad requests get
//! Modbus exceptions while the others go on.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

use crate::brokers::Subscriber;
use crate::scada::{Serve, measurement_at, runtime, site_file};

fn f32_at(regs: &[u16], at: usize) -> f32 {
    f32::from_bits(((regs[at] as u32) << 16) | regs[at + 1] as u32)
}

/// A raw Modbus TCP request (MBAP header, unit 1) and its answer's PDU.
fn raw_request(port: u16, pdu: &[u8]) -> Vec<u8> {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(5))).ok();
    let mut frame = vec![0x12, 0x34, 0, 0];
    frame.extend_from_slice(&((pdu.len() + 1) as u16).to_be_bytes());
    frame.push(1);
    frame.extend_from_slice(pdu);
    s.write_all(&frame).expect("send");
    let mut head = [0u8; 7];
    s.read_exact(&mut head).expect("an answer's header");
    assert_eq!(&head[..2], &[0x12, 0x34], "the transaction id comes back");
    let len = u16::from_be_bytes([head[4], head[5]]) as usize;
    let mut body = vec![0u8; len.saturating_sub(1)];
    s.read_exact(&mut body).expect("an answer");
    body
}

#[test]
fn modbus_registers_carry_the_values_of_the_mqtt_message_of_the_same_period() {
    use tokio_modbus::prelude::*;
    let dir = tempfile::tempdir().expect("tmp");
    let (site, ports) = site_file(dir.path());
    let serve = Serve::start(&site, &ports);
    let mqtt = Subscriber::start(ports.mqtt, "modbus-test");
    let addr: std::net::SocketAddr = format!("127.0.0.1:{}", ports.modbus).parse().expect("addr");
    let rt = runtime();
    rt.block_on(async {
        let mut ctx = tcp::connect(addr).await.expect("a Modbus client connects");
        let head = ctx
            .read_input_registers(0, 5)
            .await
            .expect("answered")
            .expect("the header");
        assert_eq!(head[0], 1, "map version");
        assert_eq!(head[2], 1, "one conveyor");
        assert_eq!(&head[3..5], &[100, 100], "blocks of 100 from register 100");

        // A garbage client loses only its own connection.
        let mut junk = std::net::TcpStream::connect(addr).expect("connect");
        // A whole frame whose protocol id is not Modbus's (0).
        junk.write_all(&[0xde, 0xad, 0xbe, 0xef, 0x00, 0x03, 0x01, 0x04, 0x00])
            .expect("send");
        junk.set_read_timeout(Some(Duration::from_secs(5))).ok();
        let mut buf = [0u8; 64];
        assert!(
            matches!(junk.read(&mut buf), Ok(0) | Err(_)),
            "the connection of a client sending garbage is closed"
        );

        let mut matched = 0;
        let mut last_total = 0.0f32;
        let until = Instant::now() + Duration::from_secs(60);
        // Four periods with frames, and material on the belt by the last.
        while matched < 4 || last_total <= 0.0 {
            assert!(
                Instant::now() < until,
                "only {matched} periods with frames matched, master total {last_total} t, in 60 s"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
            let r = ctx
                .read_input_registers(100, 30)
                .await
                .expect("answered")
                .expect("the conveyor's block");
            if r[1] == 3 {
                continue; // no period closed yet
            }
            let ms = r[4..8].iter().fold(0u64, |acc, w| (acc << 16) | *w as u64);
            let time = chrono::DateTime::from_timestamp_millis(ms as i64)
                .expect("a time")
                .to_rfc3339_opts(chrono::SecondsFormat::Millis, true);
            let Some(m) = measurement_at(&mqtt, &time) else {
                continue;
            };
            for (at, key) in [
                (8, "volume_flow_m3_h"),
                (10, "mass_flow_t_h"),
                (12, "area_mm2"),
                (14, "load_offset_mm"),
                (16, "peak_height_mm"),
                (18, "belt_speed_m_s"),
                (20, "shift_total_t"),
                (22, "total_t"),
                (24, "shift_total_m3"),
                (26, "total_m3"),
                (28, "period_s"),
            ] {
                let want = m[key].as_f64().expect(key) as f32;
                assert_eq!(f32_at(&r, at), want, "{key} of the period ending {time}");
            }
            assert_eq!(r[3] as u64, m["frames"].as_u64().expect("frames"), "frames");
            let state = ["ok", "warning", "fault"][r[1] as usize];
            assert_eq!(m["state"], state);
            // Holding registers read the same image.
            let h = ctx
                .read_holding_registers(100, 30)
                .await
                .expect("answered")
                .expect("holding registers");
            if h[4..8] == r[4..8] {
                assert_eq!(h, r);
            }
            let total = f32_at(&r, 22);
            assert!(total >= last_total, "the master total never falls");
            last_total = total;
            // Periods with frames count (the first ones pass while the simulated belt is tared).
            if r[3] > 0 {
                matched += 1;
            }
        }

        // Oversized reads, reads past the map and writes get exceptions; the client goes on.
        assert_eq!(
            ctx.read_input_registers(0, 126).await.expect("answered"),
            Err(ExceptionCode::IllegalDataValue)
        );
        assert_eq!(
            ctx.read_input_registers(190, 20).await.expect("answered"),
            Err(ExceptionCode::IllegalDataAddress)
        );
        assert_eq!(
            ctx.write_single_register(100, 7).await.expect("answered"),
            Err(ExceptionCode::IllegalFunction)
        );
        assert!(
            ctx.read_input_registers(0, 5)
                .await
                .expect("answered")
                .is_ok()
        );
    });
    // The same exceptions on the wire, byte by byte: 04 for 126 registers, 03 past the map.
    assert_eq!(
        raw_request(ports.modbus, &[0x04, 0, 0, 0, 126]),
        vec![0x84, 0x03]
    );
    assert_eq!(
        raw_request(ports.modbus, &[0x04, 0, 199, 0, 2]),
        vec![0x84, 0x02]
    );
    assert_eq!(
        raw_request(ports.modbus, &[0x05, 0, 1, 0xff, 0]),
        vec![0x85, 0x01]
    );
    let ok = raw_request(ports.modbus, &[0x04, 0, 0, 0, 1]);
    assert_eq!(ok, vec![0x04, 2, 0, 1], "register 0: the map version");
    let log = serve.stop();
    assert!(log.contains("Modbus TCP server on 127.0.0.1:"), "{log}");
    assert!(
        log.contains("not Modbus TCP"),
        "the garbage was logged: {log}"
    );
}

/// Whether the server has closed `s`: a read gives end-of-file (or a reset) instead of waiting.
fn closed_by_server(s: &mut std::net::TcpStream) -> bool {
    s.set_read_timeout(Some(Duration::from_millis(100))).ok();
    let mut buf = [0u8; 16];
    match s.read(&mut buf) {
        Ok(0) => true,
        Ok(_) => false,
        Err(e) => !matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ),
    }
}

#[test]
fn past_the_connection_limit_new_clients_are_refused_and_idle_ones_time_out() {
    use tokio_modbus::prelude::*;
    let dir = tempfile::tempdir().expect("tmp");
    let (site, ports) = site_file(dir.path());
    let text = std::fs::read_to_string(&site).expect("site");
    let listen = format!("[modbus]\nlisten = \"127.0.0.1:{}\"\n", ports.modbus);
    assert!(text.contains(&listen));
    std::fs::write(
        &site,
        text.replace(
            &listen,
            &format!("{listen}max_connections = 8\nidle_timeout_s = 3\n"),
        ),
    )
    .expect("site");
    let serve = Serve::start(&site, &ports);
    let addr: std::net::SocketAddr = format!("127.0.0.1:{}", ports.modbus).parse().expect("addr");
    let rt = runtime();
    rt.block_on(async {
        let mut plc = tcp::connect(addr).await.expect("a Modbus client connects");
        let read = |r: Result<Result<Vec<u16>, ExceptionCode>, tokio_modbus::Error>| {
            r.expect("answered").expect("the header")[0]
        };
        assert_eq!(read(plc.read_input_registers(0, 1).await), 1);
        // Twenty more clients that connect and say nothing: seven fit beside the PLC.
        let mut idle: Vec<std::net::TcpStream> = (0..20)
            .map(|_| std::net::TcpStream::connect(addr).expect("the kernel accepts"))
            .collect();
        tokio::time::sleep(Duration::from_millis(300)).await;
        let closed: Vec<bool> = idle.iter_mut().map(closed_by_server).collect();
        assert_eq!(
            closed.iter().filter(|c| !**c).count(),
            7,
            "open beside the PLC: {closed:?}"
        );
        // The PLC goes on, polling every half second, past the idle timeout.
        for _ in 0..9 {
            assert_eq!(read(plc.read_input_registers(0, 1).await), 1);
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
        // The silent ones were closed after 3 s, which makes room for a new client.
        let still: Vec<bool> = idle.iter_mut().map(closed_by_server).collect();
        assert!(
            still.iter().all(|c| *c),
            "idle connections left open: {still:?}"
        );
        let head = raw_request(ports.modbus, &[0x04, 0x00, 0x00, 0x00, 0x01]);
        assert_eq!(
            head,
            vec![0x04, 0x02, 0x00, 0x01],
            "a new client is answered"
        );
        assert_eq!(read(plc.read_input_registers(0, 1).await), 1);
    });
    let stderr = serve.stop();
    assert!(stderr.contains("a new one was closed"), "{stderr}");
}

/// A float from two registers laid out in `order` (the bytes A B C D of its big-endian form),
/// decoded as a PLC configured for that order does.
fn f32_in(order: &str, r0: u16, r1: u16) -> f32 {
    let ([p, q], [s, t]) = (r0.to_be_bytes(), r1.to_be_bytes());
    let abcd = match order {
        "ABCD" => [p, q, s, t],
        "CDAB" => [s, t, p, q],
        "BADC" => [q, p, t, s],
        "DCBA" => [t, s, q, p],
        other => panic!("{other}"),
    };
    f32::from_be_bytes(abcd)
}

#[test]
fn each_word_order_is_read_back_by_a_client_set_to_it() {
    use tokio_modbus::prelude::*;
    for order in ["ABCD", "CDAB", "BADC", "DCBA"] {
        let dir = tempfile::tempdir().expect("tmp");
        let (site, ports) = site_file(dir.path());
        let text = std::fs::read_to_string(&site).expect("site");
        let listen = format!("[modbus]\nlisten = \"127.0.0.1:{}\"\n", ports.modbus);
        std::fs::write(
            &site,
            text.replace(&listen, &format!("{listen}word_order = \"{order}\"\n")),
        )
        .expect("site");
        let serve = Serve::start(&site, &ports);
        let addr: std::net::SocketAddr =
            format!("127.0.0.1:{}", ports.modbus).parse().expect("addr");
        let rt = runtime();
        rt.block_on(async {
            let mut plc = tcp::connect(addr).await.expect("a Modbus client connects");
            let until = Instant::now() + Duration::from_secs(30);
            // A whole period: its length, 0.5 s, is exact in float32; its belt speed is 6 m/s.
            loop {
                assert!(Instant::now() < until, "{order}: no whole period in 30 s");
                let r = plc
                    .read_input_registers(100, 30)
                    .await
                    .expect("answered")
                    .expect("the block");
                let period = f32_in(order, r[28], r[29]);
                if r[1] != 3 && period == 0.5 && r[3] > 0 {
                    assert_eq!(f32_in(order, r[18], r[19]), 6.0, "{order}: belt speed");
                    let total = f32_in(order, r[26], r[27]);
                    assert!(total.is_finite() && total >= 0.0, "{order}: {total}");
                    if order != "ABCD" {
                        // Read in the default order it is another number.
                        assert_ne!(f32_in("ABCD", r[28], r[29]), 0.5, "{order}");
                    }
                    break;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        });
        serve.stop();
    }
}
