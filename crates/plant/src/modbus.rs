//! Modbus TCP (`[modbus]` in the site file): each conveyor's last period as registers a PLC polls.
//!
//! The register image is built from the [`Board`] on every request, so it holds what the MQTT
//! message and the OPC UA variables of the same period hold. Read-only: function 04 (input
//! registers) and 03 (holding registers) read the same image; every other function is refused
//! with exception 01. Floats are IEEE-754 binary32 over two registers, in the word order the map
//! asks (`word_order`: ABCD, the default, big-endian with the high word first; CDAB, BADC, DCBA).
//! The map is the table in docs/formats.md, "Modbus TCP".
//!
//! Connections are bounded: past `max_connections` a new one is closed at once while the others go
//! on, and one that sends nothing for `idle_timeout_s` (an idle client, or a half-open connection
//! whose peer vanished) is closed, so neither can starve the PLCs of file descriptors.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

use tokio::task::JoinSet;
use tokio_modbus::{ExceptionCode, Request, Response};
use tokio_util::sync::CancellationToken;

use crate::board::{Board, Reading};
use crate::log::Log;

/// `[modbus]`, checked.
#[derive(Debug, Clone)]
pub struct ModbusPlan {
    pub listen: SocketAddr,
    /// How a float's four bytes lie in its two registers.
    pub word_order: WordOrder,
    /// Connections at a time; past it new ones are closed at once.
    pub max_connections: usize,
    /// A connection that sends no request for this long is closed.
    pub idle_timeout: Duration,
}

impl ModbusPlan {
    /// The defaults of `[modbus]`.
    pub fn on(listen: SocketAddr) -> ModbusPlan {
        ModbusPlan {
            listen,
            word_order: WordOrder::Abcd,
            max_connections: DEFAULT_MAX_CONNECTIONS,
            idle_timeout: DEFAULT_IDLE_TIMEOUT,
        }
    }
}

/// `[modbus] max_connections` by default.
pub const DEFAULT_MAX_CONNECTIONS: usize = 64;
/// `[modbus] idle_timeout_s` by default: a PLC polls every few seconds at most.
pub const DEFAULT_IDLE_TIMEOUT: Duration = Duration::from_secs(60);

/// Why the Modbus server cannot start.
#[derive(Debug, thiserror::Error)]
#[error("[modbus] listen = \"{addr}\": cannot listen: {source}")]
pub struct ModbusError {
    pub addr: SocketAddr,
    pub source: std::io::Error,
}

/// The wait after a failing accept (out of file descriptors) before the next.
const ACCEPT_RETRY: Duration = Duration::from_secs(1);
/// Of many refused requests, one in this many is told.
const TELL_EVERY: u64 = 1000;

/// Register 0: the map's version; it changes when a register moves.
pub const MAP_VERSION: u16 = 1;
/// Conveyor k's block starts at `BLOCK_STRIDE * (k + 1)`.
pub const BLOCK_STRIDE: u16 = 100;
/// Registers of a block in use (the rest of the stride reads 0).
pub const BLOCK_LEN: u16 = 30;
/// The most registers one request may read (the Modbus limit for 03 and 04).
pub const MAX_READ: u16 = 125;
/// Conveyors a map holds (the block of the next would pass register 65535).
pub const MAX_CONVEYORS: usize = 650;

/// Offsets in a conveyor's block.
pub mod offset {
    /// One bit per alarm raised ([`crate::alarms::Alarm::bit`]).
    pub const STATUS: u16 = 0;
    /// 0 ok, 1 warning, 2 fault, 3 no period closed yet.
    pub const STATE: u16 = 1;
    /// Periods closed, wrapping at 65536.
    pub const PERIOD: u16 = 2;
    /// Frames in the period (65535 at most).
    pub const FRAMES: u16 = 3;
    /// The period's end: Unix time in ms, u64 over four registers, most significant first.
    pub const END_MS: u16 = 4;
    pub const VOLUME_FLOW: u16 = 8;
    pub const MASS_FLOW: u16 = 10;
    pub const CROSS_SECTION: u16 = 12;
    pub const LOAD_OFFSET: u16 = 14;
    pub const PEAK_HEIGHT: u16 = 16;
    pub const BELT_SPEED: u16 = 18;
    pub const SHIFT_TOTAL_T: u16 = 20;
    pub const TOTAL_T: u16 = 22;
    pub const SHIFT_TOTAL_M3: u16 = 24;
    pub const TOTAL_M3: u16 = 26;
    pub const PERIOD_S: u16 = 28;
}

/// The order of a float's bytes A B C D (big-endian: A the most significant) in its two registers,
/// as PLCs name it: `ABCD` (registers AB, CD: big-endian, high word first), `CDAB` (the words
/// swapped), `BADC` (the bytes of each word swapped), `DCBA` (both: little-endian).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WordOrder {
    #[default]
    Abcd,
    Cdab,
    Badc,
    Dcba,
}

impl WordOrder {
    pub const NAMES: [&str; 4] = ["ABCD", "CDAB", "BADC", "DCBA"];

    pub fn parse(s: &str) -> Option<WordOrder> {
        Some(match s {
            "ABCD" => WordOrder::Abcd,
            "CDAB" => WordOrder::Cdab,
            "BADC" => WordOrder::Badc,
            "DCBA" => WordOrder::Dcba,
            _ => return None,
        })
    }

    /// The two registers of `v`.
    pub fn registers(self, v: f32) -> [u16; 2] {
        let [a, b, c, d] = v.to_bits().to_be_bytes();
        let word = |hi: u8, lo: u8| u16::from_be_bytes([hi, lo]);
        match self {
            WordOrder::Abcd => [word(a, b), word(c, d)],
            WordOrder::Cdab => [word(c, d), word(a, b)],
            WordOrder::Badc => [word(b, a), word(d, c)],
            WordOrder::Dcba => [word(d, c), word(b, a)],
        }
    }
}

fn put_f32(regs: &mut [u16], at: u16, v: f32, order: WordOrder) {
    let [r0, r1] = order.registers(v);
    regs[at as usize] = r0;
    regs[at as usize + 1] = r1;
}

/// A conveyor's block (`BLOCK_LEN` registers) from its last period, floats in ABCD order.
pub fn block(reading: Option<&Reading>) -> [u16; BLOCK_LEN as usize] {
    block_in(reading, WordOrder::Abcd)
}

/// A conveyor's block (`BLOCK_LEN` registers) from its last period, floats in `order`; before the
/// first, state 3 and every float NaN.
pub fn block_in(reading: Option<&Reading>, order: WordOrder) -> [u16; BLOCK_LEN as usize] {
    let mut r = [0u16; BLOCK_LEN as usize];
    let floats = [
        offset::VOLUME_FLOW,
        offset::MASS_FLOW,
        offset::CROSS_SECTION,
        offset::LOAD_OFFSET,
        offset::PEAK_HEIGHT,
        offset::BELT_SPEED,
        offset::SHIFT_TOTAL_T,
        offset::TOTAL_T,
        offset::SHIFT_TOTAL_M3,
        offset::TOTAL_M3,
        offset::PERIOD_S,
    ];
    let Some(reading) = reading else {
        r[offset::STATE as usize] = 3;
        for at in floats {
            put_f32(&mut r, at, f32::NAN, order);
        }
        return r;
    };
    let m = &reading.measurement;
    r[offset::STATUS as usize] = reading.alarms.iter().fold(0, |w, a| w | a.bit());
    r[offset::STATE as usize] = match m.state {
        "fault" => 2,
        "warning" => 1,
        _ => 0,
    };
    r[offset::PERIOD as usize] = reading.period as u16;
    r[offset::FRAMES as usize] = m.frames.min(u16::MAX as usize) as u16;
    let ms = reading.end.timestamp_millis().max(0) as u64;
    for k in 0..4 {
        r[offset::END_MS as usize + k] = (ms >> (48 - 16 * k)) as u16;
    }
    let values = [
        m.volume_flow_m3_h,
        m.mass_flow_t_h.unwrap_or(f64::NAN),
        m.area_mm2,
        m.load_offset_mm,
        m.peak_height_mm,
        m.belt_speed_m_s,
        m.shift_total_t,
        m.total_t,
        m.shift_total_m3,
        m.total_m3,
        m.period_s,
    ];
    for (at, v) in floats.into_iter().zip(values) {
        put_f32(&mut r, at, v as f32, order);
    }
    r
}

/// Registers `start .. start + count` of the whole image, or the exception a request for them
/// gets: 03 for a count of 0 or above 125, 02 past the last conveyor's block.
pub fn read(board: &Board, start: u16, count: u16) -> Result<Vec<u16>, ExceptionCode> {
    read_in(board, WordOrder::Abcd, start, count)
}

/// [`read`], floats in `order`.
pub fn read_in(
    board: &Board,
    order: WordOrder,
    start: u16,
    count: u16,
) -> Result<Vec<u16>, ExceptionCode> {
    if count == 0 || count > MAX_READ {
        return Err(ExceptionCode::IllegalDataValue);
    }
    let n = board.len().min(MAX_CONVEYORS);
    let end = start as usize + count as usize;
    let size = BLOCK_STRIDE as usize * (n + 1);
    if end > size {
        return Err(ExceptionCode::IllegalDataAddress);
    }
    let mut out = Vec::with_capacity(count as usize);
    let mut cached: Option<(usize, [u16; BLOCK_LEN as usize])> = None;
    for a in start as usize..end {
        let (blk, off) = (a / BLOCK_STRIDE as usize, a % BLOCK_STRIDE as usize);
        let v = if blk == 0 {
            match off {
                0 => MAP_VERSION,
                // The heartbeat: periods the service has closed, wrapping.
                1 => (0..n)
                    .filter_map(|k| board.latest(k).map(|r| r.period))
                    .max()
                    .unwrap_or(0) as u16,
                2 => n as u16,
                3 => BLOCK_STRIDE,
                4 => BLOCK_STRIDE,
                _ => 0,
            }
        } else if off < BLOCK_LEN as usize {
            let k = blk - 1;
            if cached.as_ref().is_none_or(|(c, _)| *c != k) {
                cached = Some((k, block_in(board.latest(k).as_ref(), order)));
            }
            cached.as_ref().map_or(0, |(_, b)| b[off])
        } else {
            0
        };
        out.push(v);
    }
    Ok(out)
}

/// One client's connection.
struct Registers {
    board: Arc<Board>,
    order: WordOrder,
}

impl tokio_modbus::server::Service for Registers {
    type Request = Request<'static>;
    type Response = Response;
    type Exception = ExceptionCode;
    type Future = std::future::Ready<Result<Response, ExceptionCode>>;

    fn call(&self, req: Request<'static>) -> Self::Future {
        std::future::ready(match req {
            Request::ReadInputRegisters(a, n) => {
                read_in(&self.board, self.order, a, n).map(Response::ReadInputRegisters)
            }
            Request::ReadHoldingRegisters(a, n) => {
                read_in(&self.board, self.order, a, n).map(Response::ReadHoldingRegisters)
            }
            _ => Err(ExceptionCode::IllegalFunction),
        })
    }
}

/// Binds `[modbus] listen` and serves until `shutdown`, its task in `tasks`; returns the address it
/// listens on.
pub async fn start(
    plan: &ModbusPlan,
    board: Arc<Board>,
    log: Log,
    shutdown: CancellationToken,
    tasks: &mut JoinSet<()>,
) -> Result<SocketAddr, ModbusError> {
    let failed = |source| ModbusError {
        addr: plan.listen,
        source,
    };
    let listener = tokio::net::TcpListener::bind(plan.listen)
        .await
        .map_err(failed)?;
    let addr = listener.local_addr().map_err(failed)?;
    let server = tokio_modbus::server::tcp::Server::new(listener);
    let limits = Limits {
        order: plan.word_order,
        open: Arc::new(AtomicUsize::new(0)),
        max: plan.max_connections,
        idle: plan.idle_timeout,
    };
    tasks.spawn(serve(server, board, limits, log, shutdown));
    Ok(addr)
}

/// The bounds on the connections.
#[derive(Clone)]
struct Limits {
    order: WordOrder,
    /// Connections open now.
    open: Arc<AtomicUsize>,
    max: usize,
    idle: Duration,
}

/// A client's connection, counted while it is open and ended when it has been idle too long.
struct Connection {
    stream: tokio::net::TcpStream,
    idle: Duration,
    deadline: std::pin::Pin<Box<tokio::time::Sleep>>,
    open: Arc<AtomicUsize>,
}

impl Drop for Connection {
    fn drop(&mut self) {
        self.open.fetch_sub(1, Ordering::Relaxed);
    }
}

impl tokio::io::AsyncRead for Connection {
    fn poll_read(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
        buf: &mut tokio::io::ReadBuf<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        use std::task::Poll;
        let before = buf.filled().len();
        let this = &mut *self;
        match std::pin::Pin::new(&mut this.stream).poll_read(cx, buf) {
            Poll::Ready(r) => {
                if buf.filled().len() > before {
                    let next = tokio::time::Instant::now() + this.idle;
                    this.deadline.as_mut().reset(next);
                }
                Poll::Ready(r)
            }
            Poll::Pending => match std::future::Future::poll(this.deadline.as_mut(), cx) {
                Poll::Ready(()) => {
                    Poll::Ready(Err(std::io::Error::new(std::io::ErrorKind::TimedOut, IDLE)))
                }
                Poll::Pending => Poll::Pending,
            },
        }
    }
}

/// The error an idle connection ends with (not a client's fault worth a warning).
const IDLE: &str = "no request within the idle timeout";

impl Connection {
    /// A write that cannot go on (the client reads nothing back) also ends at the idle deadline,
    /// which reads re-arm: a client that only sends cannot hold its slot for ever.
    fn or_idle<T>(
        &mut self,
        cx: &mut std::task::Context<'_>,
        written: std::task::Poll<std::io::Result<T>>,
    ) -> std::task::Poll<std::io::Result<T>> {
        use std::task::Poll;
        match written {
            Poll::Pending => match std::future::Future::poll(self.deadline.as_mut(), cx) {
                Poll::Ready(()) => {
                    Poll::Ready(Err(std::io::Error::new(std::io::ErrorKind::TimedOut, IDLE)))
                }
                Poll::Pending => Poll::Pending,
            },
            ready => ready,
        }
    }
}

impl tokio::io::AsyncWrite for Connection {
    fn poll_write(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
        buf: &[u8],
    ) -> std::task::Poll<std::io::Result<usize>> {
        let written = std::pin::Pin::new(&mut self.stream).poll_write(cx, buf);
        self.or_idle(cx, written)
    }

    fn poll_flush(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        let flushed = std::pin::Pin::new(&mut self.stream).poll_flush(cx);
        self.or_idle(cx, flushed)
    }

    fn poll_shutdown(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        std::pin::Pin::new(&mut self.stream).poll_shutdown(cx)
    }
}

/// Accepts clients until `shutdown`, each served on a task of its own (ended with the accepting).
async fn serve(
    server: tokio_modbus::server::tcp::Server,
    board: Arc<Board>,
    limits: Limits,
    log: Log,
    shutdown: CancellationToken,
) {
    let turned_away = Arc::new(AtomicU64::new(0));
    let new_service = |stream: tokio::net::TcpStream, _peer| {
        let board = board.clone();
        let (limits, log, turned_away) = (limits.clone(), log.clone(), turned_away.clone());
        async move {
            if limits.open.fetch_add(1, Ordering::Relaxed) >= limits.max {
                limits.open.fetch_sub(1, Ordering::Relaxed);
                // Closed at once (dropped); the connections open go on.
                let n = turned_away.fetch_add(1, Ordering::Relaxed) + 1;
                if n == 1 || n.is_multiple_of(TELL_EVERY) {
                    log.warn(format_args!(
                        "Modbus: {} connections are open, the most allowed (max_connections): a new one was closed ({n} so far)",
                        limits.max
                    ));
                }
                return Ok(None);
            }
            let connection = Connection {
                stream,
                idle: limits.idle,
                deadline: Box::pin(tokio::time::sleep(limits.idle)),
                open: limits.open.clone(),
            };
            Ok(Some((
                Registers {
                    board: board.clone(),
                    order: limits.order,
                },
                connection,
            )))
        }
    };
    let refused = Arc::new(AtomicU64::new(0));
    let told = log.clone();
    // A client that sends what is not Modbus TCP loses its own connection only.
    let on_error = move |e: std::io::Error| {
        if e.kind() == std::io::ErrorKind::TimedOut && e.to_string() == IDLE {
            return;
        }
        let n = refused.fetch_add(1, Ordering::Relaxed) + 1;
        if n == 1 || n.is_multiple_of(TELL_EVERY) {
            told.warn(format_args!(
                "Modbus: a client's request was not Modbus TCP ({e}); its connection was closed ({n} so far)"
            ));
        }
    };
    loop {
        tokio::select! {
            _ = shutdown.cancelled() => return,
            r = server.serve(&new_service, on_error.clone()) => {
                // Only a failing accept ends it: wait, then go on.
                if let Err(e) = r {
                    log.warn(format_args!(
                        "Modbus: cannot accept connections: {e}; again in {} s",
                        ACCEPT_RETRY.as_secs()
                    ));
                }
            }
        }
        tokio::select! {
            _ = shutdown.cancelled() => return,
            _ = tokio::time::sleep(ACCEPT_RETRY) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_four_word_orders_lay_out_a_float_as_plcs_name_them() {
        // 612.25 = 0x4419_1000: bytes A = 0x44, B = 0x19, C = 0x10, D = 0x00.
        let v = 612.25f32;
        assert_eq!(v.to_bits(), 0x4419_1000);
        for (name, regs) in [
            ("ABCD", [0x4419, 0x1000]),
            ("CDAB", [0x1000, 0x4419]),
            ("BADC", [0x1944, 0x0010]),
            ("DCBA", [0x0010, 0x1944]),
        ] {
            let order = WordOrder::parse(name).expect("a word order");
            assert_eq!(order.registers(v), regs, "{name}");
        }
        assert_eq!(WordOrder::parse("abcd"), None);
        assert_eq!(
            WordOrder::NAMES.map(|n| WordOrder::parse(n).is_some()),
            [true; 4]
        );
    }
    use crate::Measurement;
    use crate::alarms::Alarm;
    use crate::totals::{Totaliser, TotalsStore};

    fn board_with(reading: Option<Reading>) -> (tempfile::TempDir, Board) {
        let dir = tempfile::tempdir().expect("tmp");
        let (store, _) = TotalsStore::open(dir.path(), "c1", &[]).expect("totals");
        let mut board = Board::new();
        let (i, _) = board.add("c1", Totaliser::new(store));
        if let Some(r) = reading {
            board.post(i, r);
        }
        (dir, board)
    }

    fn reading() -> Reading {
        let end = chrono::DateTime::parse_from_rfc3339("2026-12-16T10:00:01.500Z")
            .expect("time")
            .with_timezone(&chrono::Utc);
        Reading {
            measurement: Measurement {
                time: "2026-12-16T10:00:01.500Z".into(),
                period_s: 0.5,
                frames: 30,
                volume_flow_m3_h: 612.25,
                mass_flow_t_h: Some(979.6),
                area_mm2: 28_345.5,
                load_offset_mm: -12.75,
                peak_height_mm: 141.0,
                belt_speed_m_s: 6.0,
                total_m3: 1234.5,
                total_t: 1975.2,
                shift_total_m3: 12.5,
                shift_total_t: 20.0,
                state: "warning",
            },
            end,
            alarms: vec![Alarm::FlowHigh, Alarm::BeltEmpty],
            period: 65_537,
        }
    }

    fn f32_at(regs: &[u16], at: u16) -> f32 {
        f32::from_bits(((regs[at as usize] as u32) << 16) | regs[at as usize + 1] as u32)
    }

    #[test]
    fn a_block_holds_the_period_in_big_endian_words() {
        let b = block(Some(&reading()));
        // 612.25 = 0x44191000: high word first.
        assert_eq!(&b[offset::VOLUME_FLOW as usize..][..2], &[0x4419, 0x1000]);
        assert_eq!(f32_at(&b, offset::LOAD_OFFSET), -12.75);
        assert_eq!(f32_at(&b, offset::TOTAL_M3), 1234.5);
        assert_eq!(f32_at(&b, offset::PERIOD_S), 0.5);
        // flow_high is the 7th alarm, belt_empty the 6th: bits 6 and 5.
        assert_eq!(b[offset::STATUS as usize], (1 << 6) | (1 << 5));
        assert_eq!(b[offset::STATE as usize], 1);
        assert_eq!(b[offset::PERIOD as usize], 1, "65537 wraps to 1");
        assert_eq!(b[offset::FRAMES as usize], 30);
        let ms: u64 = (0..4).fold(0, |acc, k| {
            (acc << 16) | b[offset::END_MS as usize + k] as u64
        });
        assert_eq!(ms, 1_797_415_201_500);
    }

    #[test]
    fn before_the_first_period_the_floats_are_nan_and_the_state_says_so() {
        let b = block(None);
        assert_eq!(b[offset::STATE as usize], 3);
        assert!(f32_at(&b, offset::VOLUME_FLOW).is_nan());
        let mut no_density = reading();
        no_density.measurement.mass_flow_t_h = None;
        assert!(f32_at(&block(Some(&no_density)), offset::MASS_FLOW).is_nan());
    }

    #[test]
    fn reads_are_checked_against_the_limit_and_the_map() {
        let (_dir, board) = board_with(Some(reading()));
        let head = read(&board, 0, 5).expect("header");
        assert_eq!(head, vec![MAP_VERSION, 65_537u64 as u16, 1, 100, 100]);
        let all = read(&board, 100, 100).expect("the whole block");
        assert_eq!(&all[..BLOCK_LEN as usize], &block(Some(&reading()))[..]);
        assert!(all[BLOCK_LEN as usize..].iter().all(|r| *r == 0));
        assert_eq!(read(&board, 0, 0), Err(ExceptionCode::IllegalDataValue));
        assert_eq!(read(&board, 0, 126), Err(ExceptionCode::IllegalDataValue));
        assert_eq!(read(&board, 0, 125).map(|r| r.len()), Ok(125));
        assert_eq!(read(&board, 199, 1).map(|r| r.len()), Ok(1));
        assert_eq!(read(&board, 199, 2), Err(ExceptionCode::IllegalDataAddress));
        assert_eq!(
            read(&board, 65_535, 1),
            Err(ExceptionCode::IllegalDataAddress)
        );
    }
}
