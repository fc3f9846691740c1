//! `fingerctl monitor`: a terminal dashboard on ratatui. Per finger: the estimated (and, on the
//! simulator, true) angle against the setpoint with a chart of the last seconds, the pressure and
//! its reference, the valves, the mode, faults, owner and lease; the loop's timing above. Keys vent
//! the selected finger or every finger. The view is redrawn for the terminal's size at every
//! refresh, and a daemon that stops or restarts is waited for and reconnected to.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use ratatui::Frame;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph};
use softfinger_client::{ClientError, Hand, Telemetry, setpoint_kind};

use softfinger_client::TelemetryStream;
use softfinger_client::json::mode_name;

/// Seconds of history in each finger's chart.
const HISTORY_S: f64 = 5.0;
/// Points kept per second of history.
const HISTORY_HZ: f64 = 50.0;
/// No status for this long: the daemon is gone (or stopped); reconnecting is tried this often.
const STALE: Duration = Duration::from_secs(1);

/// One finger as the dashboard shows it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FingerView {
    pub name: String,
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub angle_deg: f64,
    /// NaN on hardware.
    pub true_angle_deg: f64,
    pub setpoint_deg: f64,
    pub pressure_kpa: f64,
    pub pressure_ref_kpa: f64,
    /// The diagnosis's leak estimate (over K1's conductance; NaN while unknown).
    pub leak_ratio: f64,
    pub k1: bool,
    pub k2: bool,
    pub mode: u8,
    pub faults: u32,
    /// 0: nobody.
    pub owner: u64,
    pub owner_priority: u8,
    pub lease_left_ms: u64,
    /// (t_s, estimated angle, setpoint), oldest first.
    pub history: VecDeque<(f64, f64, f64)>,
}

/// How the dashboard stands with the daemon.
#[derive(Debug, Clone, PartialEq)]
pub enum Link {
    Live,
    /// No status since then; reconnecting.
    Lost {
        why: String,
    },
}

/// Everything drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub instance: String,
    pub epoch: u32,
    pub link: Link,
    pub rate_hz: f64,
    pub cycle: u64,
    pub overruns: u64,
    pub wake_latency_us: f64,
    pub execution_us: f64,
    pub max_wake_latency_us: f64,
    pub fingers: Vec<FingerView>,
    pub selected: usize,
    /// The last thing a key did.
    pub message: String,
}

fn mode_style(mode: u8) -> Style {
    match mode {
        softfinger_shared::mode::FAULTED => Style::new().fg(Color::Red).bold(),
        softfinger_shared::mode::TRACKING | softfinger_shared::mode::TRACKING_PRESSURE => Style::new().fg(Color::Green),
        _ => Style::new().fg(Color::Gray),
    }
}

fn valve(open: bool, name: &str) -> Span<'static> {
    if open {
        Span::styled(format!("{name} open"), Style::new().fg(Color::Yellow).bold())
    } else {
        Span::raw(format!("{name} shut"))
    }
}

/// Draws the whole dashboard into the frame, whatever its size.
pub fn draw(frame: &mut Frame, view: &View) {
    let [header, body, footer] =
        Layout::vertical([Constraint::Length(2), Constraint::Min(0), Constraint::Length(1)]).areas(frame.area());
    let link = match &view.link {
        Link::Live => Span::styled("live", Style::new().fg(Color::Green)),
        Link::Lost { why } => {
            Span::styled(format!("no daemon: {why} (reconnecting)"), Style::new().fg(Color::Red).bold())
        }
    };
    frame.render_widget(
        Paragraph::new(vec![
            Line::from(vec![
                Span::raw(format!("fingerd {:?}  epoch {:#010x}  {} Hz  ", view.instance, view.epoch, view.rate_hz)),
                link,
            ]),
            Line::from(format!(
                "cycle {}  wake-up {:.0} µs (max {:.0} µs)  execution {:.1} µs  overruns {}",
                view.cycle, view.wake_latency_us, view.max_wake_latency_us, view.execution_us, view.overruns
            )),
        ]),
        header,
    );
    let rows =
        Layout::vertical(vec![Constraint::Ratio(1, view.fingers.len().max(1) as u32); view.fingers.len()]).split(body);
    for (i, (finger, area)) in view.fingers.iter().zip(rows.iter()).enumerate() {
        draw_finger(frame, *area, finger, i == view.selected);
    }
    frame.render_widget(
        Paragraph::new(format!("↑/↓ select  v vent selected  a vent all  q quit   {}", view.message)).dim(),
        footer,
    );
}

fn draw_finger(frame: &mut Frame, area: Rect, f: &FingerView, selected: bool) {
    let title = if selected { format!("▶ {}", f.name) } else { f.name.clone() };
    let block = Block::bordered().title(title).border_style(if selected { Style::new().bold() } else { Style::new() });
    let inner = block.inner(area);
    frame.render_widget(block, area);
    let [text, chart] = Layout::horizontal([Constraint::Length(44), Constraint::Min(0)]).areas(inner);
    let owner = if f.owner == 0 {
        "owner -".to_owned()
    } else if f.lease_left_ms > 0 {
        format!("owner {:#x} p{} lease {} ms", f.owner, f.owner_priority, f.lease_left_ms)
    } else {
        format!("owner {:#x} p{} no lease", f.owner, f.owner_priority)
    };
    let true_angle =
        if f.true_angle_deg.is_finite() { format!(" (true {:.2}°)", f.true_angle_deg) } else { String::new() };
    let faults =
        if f.faults == 0 { String::new() } else { format!("  {}", softfinger_shared::fault::describe(f.faults)) };
    let leak = if f.leak_ratio.is_finite() { format!(" leak {:.3}", f.leak_ratio) } else { String::new() };
    let lines = vec![
        Line::from(format!("angle {:6.2}° → {:6.2}°{true_angle}", f.angle_deg, f.setpoint_deg)),
        Line::from(format!("pressure {:6.1} kPa (ref {:6.1}){leak}", f.pressure_kpa, f.pressure_ref_kpa)),
        Line::from(vec![valve(f.k1, "K1"), Span::raw("  "), valve(f.k2, "K2")]),
        Line::from(vec![
            Span::styled(mode_name(f.mode), mode_style(f.mode)),
            Span::styled(faults, Style::new().fg(Color::Red)),
        ]),
        Line::from(owner),
    ];
    frame.render_widget(Paragraph::new(lines), text);
    if chart.width < 10 || chart.height < 3 {
        return;
    }
    let angles: Vec<(f64, f64)> = f.history.iter().map(|&(t, a, _)| (t, a)).collect();
    let setpoints: Vec<(f64, f64)> = f.history.iter().map(|&(t, _, s)| (t, s)).collect();
    let t_end = f.history.back().map_or(HISTORY_S, |&(t, _, _)| t);
    let datasets = vec![
        Dataset::default()
            .name("setpoint")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .fg(Color::Blue)
            .data(&setpoints),
        Dataset::default()
            .name("angle")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .fg(Color::Green)
            .data(&angles),
    ];
    frame.render_widget(
        Chart::new(datasets).x_axis(Axis::default().bounds([t_end - HISTORY_S, t_end])).y_axis(
            Axis::default()
                .bounds([f.min_angle_deg, f.max_angle_deg])
                .labels([format!("{:.0}°", f.min_angle_deg), format!("{:.0}°", f.max_angle_deg)]),
        ),
        chart,
    );
}

/// The dashboard's connection to the daemon and what it has seen.
pub struct Monitor {
    hand: Option<(Hand, TelemetryStream)>,
    pub view: View,
    last_status: Instant,
    last_attempt: Instant,
    last_point_s: f64,
}

impl Monitor {
    pub fn new(hand: Hand) -> Result<Self, ClientError> {
        let telemetry = hand.telemetry()?;
        let view = View {
            instance: hand.instance().to_owned(),
            epoch: hand.epoch(),
            link: Link::Live,
            rate_hz: 0.0,
            cycle: 0,
            overruns: 0,
            wake_latency_us: 0.0,
            execution_us: 0.0,
            max_wake_latency_us: 0.0,
            fingers: Vec::new(),
            selected: 0,
            message: String::new(),
        };
        Ok(Self {
            hand: Some((hand, telemetry)),
            view,
            last_status: Instant::now(),
            last_attempt: Instant::now(),
            last_point_s: f64::NEG_INFINITY,
        })
    }

    /// Takes in what arrived: telemetry, the status, a restart or a lost daemon.
    pub fn refresh(&mut self) {
        let now = Instant::now();
        let Some((hand, telemetry)) = &self.hand else {
            if now.duration_since(self.last_attempt) >= STALE {
                self.last_attempt = now;
                self.reconnect();
            }
            return;
        };
        let mut samples = Vec::new();
        while let Ok(Some(sample)) = telemetry.receive() {
            samples.push(sample);
        }
        let status = hand.status(Duration::ZERO).ok();
        for sample in &samples {
            self.take_telemetry(sample);
        }
        match status {
            Some(status) if status.epoch != self.view.epoch => {
                self.view.message = format!("fingerd restarted (epoch {:#010x}): reconnecting", status.epoch);
                self.hand = None;
                self.reconnect();
            }
            Some(status) => {
                self.last_status = now;
                self.view.link = Link::Live;
                self.take_status(&status);
            }
            None if now.duration_since(self.last_status) >= STALE => {
                self.view.link = Link::Lost { why: "no status for a second".into() };
                self.hand = None;
                self.last_attempt = now;
            }
            None => {}
        }
    }

    fn reconnect(&mut self) {
        match Hand::connect(&self.view.instance).and_then(|hand| Ok((hand.telemetry()?, hand))) {
            Ok((telemetry, hand)) => {
                self.view.epoch = hand.epoch();
                self.view.link = Link::Live;
                self.last_status = Instant::now();
                self.last_point_s = f64::NEG_INFINITY;
                for f in &mut self.view.fingers {
                    f.history.clear();
                }
                self.hand = Some((hand, telemetry));
            }
            Err(e) => self.view.link = Link::Lost { why: e.to_string() },
        }
    }

    fn take_telemetry(&mut self, sample: &Telemetry) {
        let count = usize::from(sample.finger_count).min(softfinger_shared::MAX_FINGERS);
        if self.view.fingers.len() != count {
            self.view.fingers.resize(count, FingerView::default());
        }
        let t_s = sample.t_ns as f64 * 1e-9;
        let point = t_s - self.last_point_s >= 1.0 / HISTORY_HZ;
        if point {
            self.last_point_s = t_s;
        }
        for (view, f) in self.view.fingers.iter_mut().zip(&sample.finger) {
            view.angle_deg = f.theta_est_deg;
            view.true_angle_deg = f.theta_true_deg;
            view.leak_ratio = f.leak_ratio;
            view.setpoint_deg = f.setpoint_deg;
            view.pressure_kpa = f.p_meas_kpa;
            view.pressure_ref_kpa = f.p_ref_kpa;
            (view.k1, view.k2) = (f.k1 == 1, f.k2 == 1);
            view.mode = f.mode;
            view.faults = f.faults;
            if point {
                view.history.push_back((t_s, f.theta_est_deg, f.setpoint_deg));
                while view.history.front().is_some_and(|&(t, _, _)| t < t_s - HISTORY_S) {
                    view.history.pop_front();
                }
            }
        }
        self.view.cycle = sample.cycle;
        self.view.overruns = sample.timing.overruns;
        self.view.wake_latency_us = sample.timing.wake_latency_ns as f64 * 1e-3;
        self.view.execution_us = sample.timing.execution_ns as f64 * 1e-3;
    }

    fn take_status(&mut self, status: &softfinger_shared::Status) {
        self.view.rate_hz = status.rate_hz;
        self.view.max_wake_latency_us = status.max_wake_latency_ns as f64 * 1e-3;
        let count = usize::from(status.finger_count).min(softfinger_shared::MAX_FINGERS);
        if self.view.fingers.len() != count {
            self.view.fingers.resize(count, FingerView::default());
        }
        for (view, f) in self.view.fingers.iter_mut().zip(&status.finger) {
            view.name = f.name.as_str().to_owned();
            (view.min_angle_deg, view.max_angle_deg) = (f.min_angle_deg, f.max_angle_deg);
            view.owner = f.owner_client_id;
            view.owner_priority = f.owner_priority;
            view.lease_left_ms = f.lease_left_ms;
        }
        self.view.selected = self.view.selected.min(count.saturating_sub(1));
    }

    /// Vents `names` at the highest priority; the outcome becomes the footer's message.
    fn vent(&mut self, names: Vec<String>) {
        let Some((hand, _)) = &mut self.hand else {
            self.view.message = "not connected: nothing vented".into();
            return;
        };
        let vented = names.iter().try_for_each(|name| hand.command(name, setpoint_kind::VENT, 0.0, 255, 0));
        self.view.message = match vented {
            Ok(()) => format!("vented {}", names.join(", ")),
            Err(e) => format!("vent failed: {e}"),
        };
    }

    /// Acts on a key; false to quit.
    pub fn key(&mut self, code: KeyCode) -> bool {
        let count = self.view.fingers.len();
        match code {
            KeyCode::Char('q') | KeyCode::Esc => return false,
            KeyCode::Up => self.view.selected = self.view.selected.saturating_sub(1),
            KeyCode::Down if count > 0 => self.view.selected = (self.view.selected + 1).min(count - 1),
            KeyCode::Char('v') => {
                if let Some(f) = self.view.fingers.get(self.view.selected) {
                    self.vent(vec![f.name.clone()]);
                }
            }
            KeyCode::Char('a') => self.vent(self.view.fingers.iter().map(|f| f.name.clone()).collect()),
            _ => {}
        }
        true
    }
}

/// Runs the dashboard on the terminal until `q`.
pub fn run(hand: Hand, rate_hz: f64) -> Result<(), ClientError> {
    let mut monitor = Monitor::new(hand)?;
    let mut terminal = ratatui::try_init().map_err(|e| {
        ClientError::Input(format!("monitor needs a terminal ({e}); in scripts use `fingerctl status` or `record`"))
    })?;
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let result = (|| -> std::io::Result<()> {
        loop {
            monitor.refresh();
            terminal.draw(|frame| draw(frame, &monitor.view))?;
            if event::poll(period)?
                && let Event::Key(key) = event::read()?
                && key.kind == KeyEventKind::Press
                && !monitor.key(key.code)
            {
                return Ok(());
            }
        }
    })();
    ratatui::restore();
    result.map_err(|e| ClientError::io(std::path::Path::new("the terminal"))(Box::new(e)))
}

#[cfg(test)]
mod tests {
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;

    use super::*;

    fn text(terminal: &Terminal<TestBackend>) -> String {
        let buffer = terminal.backend().buffer();
        let width = buffer.area.width as usize;
        let symbols: Vec<&str> = buffer.content.iter().map(|c| c.symbol()).collect();
        symbols.chunks(width).map(|row| row.concat() + "\n").collect()
    }

    fn view() -> View {
        let finger = |name: &str, angle: f64, mode: u8| FingerView {
            name: name.into(),
            max_angle_deg: 90.0,
            angle_deg: angle,
            true_angle_deg: angle + 0.1,
            setpoint_deg: 30.0,
            pressure_kpa: 150.0,
            pressure_ref_kpa: 151.0,
            leak_ratio: 0.02,
            k1: mode == softfinger_shared::mode::TRACKING,
            mode,
            owner: if mode == softfinger_shared::mode::TRACKING { 0xabc } else { 0 },
            owner_priority: 1,
            lease_left_ms: 200,
            history: (0..100).map(|k| (f64::from(k) * 0.02, 25.0 + f64::from(k) * 0.05, 30.0)).collect(),
            ..FingerView::default()
        };
        View {
            instance: "test".into(),
            epoch: 0x1234,
            link: Link::Live,
            rate_hz: 5000.0,
            cycle: 42,
            overruns: 3,
            wake_latency_us: 20.0,
            execution_us: 4.5,
            max_wake_latency_us: 900.0,
            fingers: vec![
                finger("thumb", 29.9, softfinger_shared::mode::TRACKING),
                finger("index", 0.0, softfinger_shared::mode::VENTED),
                FingerView {
                    faults: softfinger_shared::fault::SENSOR_INVALID,
                    ..finger("middle", 0.0, softfinger_shared::mode::FAULTED)
                },
            ],
            selected: 1,
            message: String::new(),
        }
    }

    #[test]
    fn every_finger_is_drawn_with_its_state_at_every_size() {
        let view = view();
        let mut terminal = Terminal::new(TestBackend::new(120, 30)).unwrap();
        terminal.draw(|frame| draw(frame, &view)).unwrap();
        let shown = text(&terminal);
        for expected in [
            "epoch 0x00001234",
            "5000 Hz",
            "live",
            "overruns 3",
            "thumb",
            "▶ index",
            "middle",
            "angle  29.90° →  30.00° (true 30.00°)",
            "K1 open",
            "K2 shut",
            "tracking",
            "vented",
            "faulted",
            "sensor invalid",
            "owner 0xabc p1 lease 200 ms",
            "v vent selected",
        ] {
            assert!(shown.contains(expected), "{expected:?} missing from\n{shown}");
        }
        // A resized terminal is drawn for its new size, however small or large.
        for (width, height) in [(40, 10), (200, 60), (1, 1)] {
            terminal.backend_mut().resize(width, height);
            terminal.draw(|frame| draw(frame, &view)).unwrap();
            assert_eq!(terminal.backend().buffer().area, Rect::new(0, 0, width, height));
        }
        let lost = View { link: Link::Lost { why: "no status".into() }, ..view };
        terminal.backend_mut().resize(120, 30);
        terminal.draw(|frame| draw(frame, &lost)).unwrap();
        assert!(text(&terminal).contains("no daemon: no status (reconnecting)"));
    }

    /// Serves the simulated hand on `instance` in this process until SIGTERM.
    fn daemon(instance: &str) -> std::thread::JoinHandle<()> {
        let instance = instance.to_owned();
        std::thread::spawn(move || {
            let config = softfinger::config::Config::parse(softfinger::config::SIM_CONFIG, "sim.toml").unwrap();
            softfinger::daemon::run::run(&config, &instance, &[]).unwrap();
        })
    }

    fn until(monitor: &mut Monitor, what: &str, done: impl Fn(&View) -> bool) {
        let deadline = Instant::now() + Duration::from_secs(10);
        while !done(&monitor.view) {
            assert!(Instant::now() < deadline, "never: {what}; the view: {:?}", monitor.view.link);
            monitor.refresh();
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    #[test]
    fn it_vents_from_a_key_and_follows_a_daemon_that_stops_and_starts_again() {
        let instance = format!("mon{}", std::process::id());
        let first = daemon(&instance);
        let connect = || loop {
            if let Ok(hand) = Hand::connect(&instance) {
                return hand;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut monitor = Monitor::new(connect()).unwrap();
        let first_epoch = monitor.view.epoch;
        until(&mut monitor, "five fingers", |v| v.fingers.len() == 5 && v.fingers[1].name == "index");
        connect().command("index", setpoint_kind::ANGLE, 30.0, 1, 0).unwrap();
        until(&mut monitor, "index tracking", |v| v.fingers[1].mode == softfinger_shared::mode::TRACKING);
        monitor.view.selected = 1;
        assert!(monitor.key(KeyCode::Char('v')));
        assert_eq!(monitor.view.message, "vented index");
        until(&mut monitor, "index vented", |v| v.fingers[1].mode == softfinger_shared::mode::VENTED);

        nix::sys::signal::raise(nix::sys::signal::Signal::SIGTERM).unwrap();
        first.join().unwrap();
        until(&mut monitor, "the daemon missed", |v| matches!(v.link, Link::Lost { .. }));
        let second = daemon(&instance);
        until(&mut monitor, "the new daemon", |v| v.link == Link::Live && v.epoch != first_epoch);
        until(&mut monitor, "its telemetry", |v| v.fingers.len() == 5 && v.cycle > 0);
        assert!(monitor.key(KeyCode::Char('a')));
        assert!(monitor.view.message.starts_with("vented thumb"), "{}", monitor.view.message);
        nix::sys::signal::raise(nix::sys::signal::Signal::SIGTERM).unwrap();
        second.join().unwrap();
    }

    #[test]
    fn keys_move_the_selection_and_quit() {
        let mut monitor = Monitor {
            hand: None,
            view: view(),
            last_status: Instant::now(),
            last_attempt: Instant::now(),
            last_point_s: 0.0,
        };
        assert!(monitor.key(KeyCode::Down));
        assert_eq!(monitor.view.selected, 2);
        assert!(monitor.key(KeyCode::Down));
        assert_eq!(monitor.view.selected, 2, "stays on the last finger");
        assert!(monitor.key(KeyCode::Up));
        assert_eq!(monitor.view.selected, 1);
        assert!(monitor.key(KeyCode::Char('v')));
        assert_eq!(monitor.view.message, "not connected: nothing vented");
        assert!(!monitor.key(KeyCode::Char('q')));
    }
}
