//! `vcc monitor`: a terminal UI (ratatui) attached to a running domain: the controller's state
//! and transition log, the visual error and the command over the last seconds, the rate and
//! staleness of every input, the timing percentiles and the rejection counters, all from
//! `ControllerStatus` v2 and the input streams; `--once --json` prints one snapshot for
//! scripts.
//!
//! The monitor only subscribes: it runs outside the real-time process and never slows it down
//! (iceoryx2 subscribers with safe overflow; a slow monitor loses samples, not the loop).

use std::collections::VecDeque;
use std::io::Write;
use std::time::{Duration, Instant};

use clap::Args;
use serde_json::{Value, json};
use vcc_ipc::clock::monotonic_ns;
use vcc_ipc::msgs::status::REJECT_NAMES;
use vcc_ipc::msgs::{
    CommandMode, ControllerState, ControllerStatus, FaultReasons, JointCommand, JointState,
    StereoFeatures,
};
use vcc_ipc::{IpcNode, Subscriber};

use super::Failure;
use super::ipc_common::{self, DomainArg, ipc};
use super::listen::status_json;

/// Long help of `vcc monitor`.
pub const LONG_ABOUT: &str = "\
A live view of a running domain in the terminal (works over SSH): the controller's state, why it \
waits or holds, and the log of its transitions; the visual error (|e_lin| px, |e_w| deg) and the \
joint command over the last --history seconds; the rate and staleness of every input (stereo \
features, joint states, commands, status); the cycle's compute time and wake-up lateness \
percentiles; the rejection counters by cause. Everything comes from ControllerStatus v2 \
(published by vcc-rt at 10 Hz) and the input streams; the monitor only subscribes, so it never \
slows the real-time process. Keys: q or Esc quits.

--once collects for --window seconds and prints one snapshot (--json: one JSON object: the \
latest status as `vcc listen --json` prints it, the inputs' rates and ages, the first and last \
visual error of the window, the transitions seen) and exits: 0 with a status, 1 if no \
ControllerStatus arrived (is vcc-rt running in that domain?).";

/// Arguments of `vcc monitor`.
#[derive(Debug, Clone, Args)]
pub struct MonitorArgs {
    #[command(flatten)]
    domain: DomainArg,
    /// Print one snapshot after --window seconds and exit (no terminal UI).
    #[arg(long)]
    once: bool,
    /// With --once: one JSON object.
    #[arg(long)]
    json: bool,
    /// With --once: how long to collect, s.
    #[arg(long, default_value_t = 1.5, value_name = "S")]
    window: f64,
    /// Seconds of error and command history plotted.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    history: f64,
    /// Stop the terminal UI after this many seconds (0 = until q).
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    duration: f64,
}

/// The node name of `vcc monitor`.
pub const NODE_NAME: &str = "vcc-monitor";

/// Arrivals of one input: rate over the last second and the newest sample's age.
#[derive(Debug, Default)]
struct Input {
    arrivals: VecDeque<Instant>,
    count: u64,
    /// Reference time (capture / sample time) of the newest sample, ns.
    newest_t_ns: Option<u64>,
}

impl Input {
    fn note(&mut self, t_ns: u64) {
        let now = Instant::now();
        self.arrivals.push_back(now);
        self.count += 1;
        self.newest_t_ns = Some(t_ns);
        while self
            .arrivals
            .front()
            .is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1))
        {
            self.arrivals.pop_front();
        }
    }

    /// Samples per second over the last second.
    fn rate_hz(&self) -> f64 {
        let now = Instant::now();
        self.arrivals
            .iter()
            .filter(|t| now.duration_since(**t) <= Duration::from_secs(1))
            .count() as f64
    }

    /// Age of the newest sample, ms.
    fn age_ms(&self) -> Option<f64> {
        self.newest_t_ns
            .map(|t| monotonic_ns().saturating_sub(t) as f64 / 1e6)
    }

    fn json(&self) -> Value {
        json!({"rate_hz": self.rate_hz(), "age_ms": self.age_ms(), "count": self.count})
    }
}

/// One transition seen in the status stream.
#[derive(Debug, Clone)]
struct TransitionSeen {
    t_s: f64,
    from: &'static str,
    to: &'static str,
    cause: &'static str,
    cycle: u64,
}

/// What the monitor has collected.
struct Monitor {
    status_sub: Subscriber<ControllerStatus>,
    features_sub: Subscriber<StereoFeatures>,
    joints_sub: Subscriber<JointState>,
    commands_sub: Subscriber<JointCommand>,
    t0: Instant,
    history: f64,
    status: Option<ControllerStatus>,
    inputs: [Input; 4],
    /// `(t s, |e_lin| px, |e_w| deg)` per status sample.
    errors: VecDeque<(f64, f64, f64)>,
    /// `(t s, command values)` at most every 20 ms.
    commands: VecDeque<(f64, [f64; 6])>,
    command_mode: u32,
    transitions: Vec<TransitionSeen>,
}

const INPUT_NAMES: [&str; 4] = [
    "stereo_features",
    "joint_state",
    "joint_command",
    "controller_status",
];

fn state_name(v: u32) -> &'static str {
    ControllerState::from_u32(v).map_or("unknown", ControllerState::name)
}

impl Monitor {
    fn new(node: &IpcNode, domain: &vcc_ipc::Domain, history: f64) -> Result<Self, Failure> {
        Ok(Self {
            status_sub: ipc_common::open::<ControllerStatus>(node, domain)?
                .subscriber(None)
                .map_err(ipc)?,
            features_sub: ipc_common::open::<StereoFeatures>(node, domain)?
                .subscriber(None)
                .map_err(ipc)?,
            joints_sub: ipc_common::open::<JointState>(node, domain)?
                .subscriber(None)
                .map_err(ipc)?,
            commands_sub: ipc_common::open::<JointCommand>(node, domain)?
                .subscriber(None)
                .map_err(ipc)?,
            t0: Instant::now(),
            history,
            status: None,
            inputs: Default::default(),
            errors: VecDeque::new(),
            commands: VecDeque::new(),
            command_mode: 0,
            transitions: Vec::new(),
        })
    }

    fn t(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// Takes everything that arrived.
    fn poll(&mut self) -> Result<(), Failure> {
        while let Some(r) = self.features_sub.receive().map_err(ipc)? {
            self.inputs[0].note(r.msg.t_capture_ns);
        }
        while let Some(r) = self.joints_sub.receive().map_err(ipc)? {
            self.inputs[1].note(r.msg.t_ns);
        }
        while let Some(r) = self.commands_sub.receive().map_err(ipc)? {
            self.inputs[2].note(r.msg.t_ns);
            let t = self.t();
            if self.commands.back().is_none_or(|(t0, _)| t - t0 >= 0.02) {
                self.commands
                    .push_back((t, vcc_ipc::msgs::first6(&r.msg.values)));
                self.command_mode = r.msg.mode;
            }
        }
        while let Some(r) = self.status_sub.receive().map_err(ipc)? {
            let s = r.msg;
            self.inputs[3].note(s.t_ns);
            let t = self.t();
            let known = self.status.map_or(0, |p| p.transitions);
            if s.transitions > known && s.transitions > 0 {
                self.transitions.push(TransitionSeen {
                    t_s: t,
                    from: state_name(s.last_from),
                    to: state_name(s.last_to),
                    cause: s.last_cause_name(),
                    cycle: s.last_transition_cycle,
                });
            }
            self.errors
                .push_back((t, s.e_lin_px, s.e_ang_rad.to_degrees()));
            self.status = Some(s);
        }
        let t = self.t();
        let keep = self.history;
        while self.errors.front().is_some_and(|(t0, ..)| t - t0 > keep) {
            self.errors.pop_front();
        }
        while self.commands.front().is_some_and(|(t0, _)| t - t0 > keep) {
            self.commands.pop_front();
        }
        Ok(())
    }

    fn snapshot_json(&self, window_errors: &[(f64, f64, f64)]) -> Value {
        let finite = |v: f64| v.is_finite().then_some(v);
        let first = window_errors.iter().find_map(|e| finite(e.1));
        let last = window_errors.iter().rev().find_map(|e| finite(e.1));
        json!({
            "status": self.status.as_ref().map(status_json),
            "inputs": INPUT_NAMES.iter().zip(&self.inputs)
                .map(|(n, i)| ((*n).to_owned(), i.json()))
                .collect::<serde_json::Map<_, _>>(),
            "error": {"samples": window_errors.len(), "e_lin_px_first": first,
                      "e_lin_px_last": last},
            "transitions": self.transitions.iter().map(|t| json!({
                "t_s": t.t_s, "from": t.from, "to": t.to, "cause": t.cause, "cycle": t.cycle,
            })).collect::<Vec<_>>(),
        })
    }
}

/// Runs `vcc monitor`.
pub fn run(args: &MonitorArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let domain = args.domain.resolve()?;
    for (name, v) in [("--window", args.window), ("--history", args.history)] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(Failure::usage(anyhow::anyhow!(
                "{name}: must be > 0, got {v}"
            )));
        }
    }
    let node = ipc_common::start_node(&domain, NODE_NAME)?;
    let mut m = Monitor::new(&node, &domain, args.history.max(args.window))?;
    if args.once {
        return run_once(args, &node, &mut m, &domain, out);
    }
    run_tui(args, &node, &mut m, &domain)
}

fn run_once(
    args: &MonitorArgs,
    node: &IpcNode,
    m: &mut Monitor,
    domain: &vcc_ipc::Domain,
    out: &mut dyn Write,
) -> Result<(), Failure> {
    let end = Instant::now() + Duration::from_secs_f64(args.window);
    while Instant::now() < end {
        m.poll()?;
        if !ipc_common::sleep_until(node, Instant::now() + Duration::from_millis(5))? {
            break;
        }
    }
    m.poll()?;
    let errors: Vec<(f64, f64, f64)> = m.errors.iter().copied().collect();
    if args.json {
        writeln!(out, "{}", m.snapshot_json(&errors))?;
    } else {
        for line in text_lines(m) {
            writeln!(out, "{line}")?;
        }
    }
    if m.status.is_none() {
        return Err(Failure::other(anyhow::anyhow!(
            "no ControllerStatus within {} s in domain `{}` (is vcc-rt running there?)",
            args.window,
            domain.name()
        )));
    }
    Ok(())
}

/// The state, inputs, timing and rejections as text lines (`--once` and the UI's panels).
fn text_lines(m: &Monitor) -> Vec<String> {
    let mut v = Vec::new();
    match &m.status {
        None => v.push("no ControllerStatus yet".to_owned()),
        Some(s) => {
            let why = if s.wait_cause != 0 {
                format!(" ({})", s.wait_cause_name())
            } else {
                String::new()
            };
            let faults: Vec<&str> = FaultReasons(s.faults).names().collect();
            v.push(format!(
                "state {}{why}  controller {}  cycles {}  faults [{}]  overruns {}",
                s.state_name(),
                s.controller_name(),
                s.cycles,
                faults.join(","),
                s.overruns
            ));
            v.push(format!(
                "|e_lin| {:.2} px  |e_w| {:.3} deg  cond(J) {:.1}  cond(J_X) {:.1}  target seq {}",
                s.e_lin_px,
                s.e_ang_rad.to_degrees(),
                s.cond_j,
                s.cond_jx,
                s.target_seq
            ));
            if s.theta_count > 0 {
                v.push(format!(
                    "estimate: |dTheta|/|Theta0| {:.3} %  max |dTheta_i| {:.4}",
                    s.theta_rel_dev * 100.0,
                    s.theta_max_abs_dev
                ));
            }
            v.push(format!(
                "compute us p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1}; lateness us p50 {:.1} \
                 p99 {:.1} p99.9 {:.1} max {:.1}",
                s.compute_p50_ns as f64 / 1e3,
                s.compute_p99_ns as f64 / 1e3,
                s.compute_p999_ns as f64 / 1e3,
                s.compute_max_ns as f64 / 1e3,
                s.lateness_p50_ns as f64 / 1e3,
                s.lateness_p99_ns as f64 / 1e3,
                s.lateness_p999_ns as f64 / 1e3,
                s.lateness_max_ns as f64 / 1e3,
            ));
            let mut rej = Vec::new();
            for (what, a) in [
                ("features", &s.feature_rejects),
                ("joint states", &s.joint_state_rejects),
                ("targets", &s.target_rejects),
            ] {
                for (n, c) in REJECT_NAMES.iter().zip(a.iter()) {
                    if *c > 0 {
                        rej.push(format!("{what} {n} x{c}"));
                    }
                }
            }
            v.push(format!(
                "rejected: {}",
                if rej.is_empty() {
                    "none".to_owned()
                } else {
                    rej.join(", ")
                }
            ));
        }
    }
    for (n, i) in INPUT_NAMES.iter().zip(&m.inputs) {
        v.push(format!(
            "input {n}: {:.0} Hz, newest {}",
            i.rate_hz(),
            i.age_ms()
                .map_or("-".to_owned(), |a| format!("{a:.1} ms old"))
        ));
    }
    v
}

// ---- the terminal UI ----

fn run_tui(
    args: &MonitorArgs,
    node: &IpcNode,
    m: &mut Monitor,
    domain: &vcc_ipc::Domain,
) -> Result<(), Failure> {
    use ratatui::crossterm::event::{self, Event, KeyCode, KeyModifiers};
    let mut terminal = ratatui::try_init()
        .map_err(|e| Failure::other(anyhow::anyhow!("terminal: {e} (use --once for scripts)")))?;
    let end =
        (args.duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(args.duration));
    let title = format!("vcc monitor: domain `{}` (q quits)", domain.name());
    let result = (|| -> Result<(), Failure> {
        loop {
            m.poll()?;
            terminal
                .draw(|f| draw(f, m, &title))
                .map_err(|e| Failure::other(anyhow::anyhow!("terminal: {e}")))?;
            if event::poll(Duration::from_millis(100))
                .map_err(|e| Failure::other(anyhow::anyhow!("terminal: {e}")))?
                && let Event::Key(k) =
                    event::read().map_err(|e| Failure::other(anyhow::anyhow!("terminal: {e}")))?
                && (matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
                    || (k.code == KeyCode::Char('c')
                        && k.modifiers.contains(KeyModifiers::CONTROL)))
            {
                return Ok(());
            }
            if end.is_some_and(|e| Instant::now() >= e) {
                return Ok(());
            }
            if !ipc_common::sleep_until(node, Instant::now())? {
                return Ok(());
            }
        }
    })();
    ratatui::restore();
    result
}

fn draw(f: &mut ratatui::Frame<'_>, m: &Monitor, title: &str) {
    use ratatui::layout::{Constraint, Layout};
    use ratatui::style::{Color, Style};
    use ratatui::symbols::Marker;
    use ratatui::text::Line;
    use ratatui::widgets::{Axis, Block, Borders, Chart, Dataset, GraphType, Paragraph};

    let [top, charts, bottom] = Layout::vertical([
        Constraint::Length(8),
        Constraint::Min(10),
        Constraint::Length(10),
    ])
    .areas(f.area());
    let lines: Vec<Line<'_>> = text_lines(m).into_iter().map(Line::from).collect();
    f.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(title)),
        top,
    );

    let [err_area, cmd_area] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(charts);
    let t_now = m.t();
    let t_min = t_now - m.history;
    let e_lin: Vec<(f64, f64)> = m
        .errors
        .iter()
        .filter(|e| e.1.is_finite())
        .map(|e| (e.0, e.1))
        .collect();
    let e_w: Vec<(f64, f64)> = m
        .errors
        .iter()
        .filter(|e| e.2.is_finite())
        .map(|e| (e.0, e.2))
        .collect();
    let y_max = e_lin.iter().chain(&e_w).map(|p| p.1).fold(1.0, f64::max);
    let chart = Chart::new(vec![
        Dataset::default()
            .name("|e_lin| px")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::default().fg(Color::Cyan))
            .data(&e_lin),
        Dataset::default()
            .name("|e_w| deg")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::default().fg(Color::Yellow))
            .data(&e_w),
    ])
    .block(Block::default().borders(Borders::ALL).title("visual error"))
    .x_axis(
        Axis::default()
            .bounds([t_min, t_now])
            .labels([format!("{:.0} s", -m.history), "now".to_owned()]),
    )
    .y_axis(
        Axis::default()
            .bounds([0.0, y_max * 1.05])
            .labels(["0".to_owned(), format!("{:.1}", y_max)]),
    );
    f.render_widget(chart, err_area);

    let colours = [
        Color::Red,
        Color::Green,
        Color::Blue,
        Color::Magenta,
        Color::Cyan,
        Color::Yellow,
    ];
    let series: Vec<Vec<(f64, f64)>> = (0..6)
        .map(|j| m.commands.iter().map(|(t, v)| (*t, v[j])).collect())
        .collect();
    let c_max = series
        .iter()
        .flatten()
        .map(|p| p.1.abs())
        .fold(1e-3, f64::max);
    let unit = match CommandMode::from_u32(m.command_mode) {
        Some(CommandMode::Torque) => "N m",
        Some(CommandMode::Velocity) => "rad/s",
        _ => "hold",
    };
    let datasets: Vec<Dataset<'_>> = series
        .iter()
        .enumerate()
        .map(|(j, d)| {
            Dataset::default()
                .name(format!("j{}", j + 1))
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(colours[j]))
                .data(d)
        })
        .collect();
    let chart = Chart::new(datasets)
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(format!("joint command ({unit})")),
        )
        .x_axis(
            Axis::default()
                .bounds([t_min, t_now])
                .labels([format!("{:.0} s", -m.history), "now".to_owned()]),
        )
        .y_axis(Axis::default().bounds([-c_max, c_max]).labels([
            format!("{:.2}", -c_max),
            "0".to_owned(),
            format!("{c_max:.2}"),
        ]));
    f.render_widget(chart, cmd_area);

    let [hist_area, log_area] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(bottom);
    draw_latency(f, m, hist_area);
    let log: Vec<Line<'_>> = m
        .transitions
        .iter()
        .rev()
        .take(8)
        .map(|t| {
            Line::from(format!(
                "{:7.2} s  {} -> {} ({}) at cycle {}",
                t.t_s, t.from, t.to, t.cause, t.cycle
            ))
        })
        .collect();
    let log = if log.is_empty() {
        vec![Line::from(match &m.status {
            Some(s) if s.transitions > 0 => format!(
                "before this monitor: {} -> {} ({}) at cycle {}",
                state_name(s.last_from),
                state_name(s.last_to),
                s.last_cause_name(),
                s.last_transition_cycle
            ),
            _ => "no transition yet".to_owned(),
        })]
    } else {
        log
    };
    f.render_widget(
        Paragraph::new(log).block(
            Block::default()
                .borders(Borders::ALL)
                .title("transitions (newest first)"),
        ),
        log_area,
    );
}

/// The latency histogram: compute time and wake-up lateness percentiles, us.
fn draw_latency(f: &mut ratatui::Frame<'_>, m: &Monitor, area: ratatui::layout::Rect) {
    use ratatui::widgets::{Bar, BarChart, BarGroup, Block, Borders};
    let Some(s) = &m.status else {
        f.render_widget(
            Block::default().borders(Borders::ALL).title("latency (us)"),
            area,
        );
        return;
    };
    let us = |ns: u64| ns / 1000;
    let group = |label: &'static str, v: [u64; 4]| {
        let names = ["p50", "p99", "p99.9", "max"];
        BarGroup::default().label(label).bars(
            &names
                .iter()
                .zip(v)
                .map(|(n, x)| Bar::default().label(*n).value(x))
                .collect::<Vec<_>>(),
        )
    };
    let chart = BarChart::default()
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title("latency (us): compute | wake-up lateness"),
        )
        .bar_width(5)
        .group_gap(2)
        .data(group(
            "compute",
            [
                us(s.compute_p50_ns),
                us(s.compute_p99_ns),
                us(s.compute_p999_ns),
                us(s.compute_max_ns),
            ],
        ))
        .data(group(
            "lateness",
            [
                us(s.lateness_p50_ns),
                us(s.lateness_p99_ns),
                us(s.lateness_p999_ns),
                us(s.lateness_max_ns),
            ],
        ));
    f.render_widget(chart, area);
}
