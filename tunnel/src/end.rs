//! One end of the tunnel: the services this end produces go from local iceoryx2 subscribers to
//! iceoryx2's Zenoh relays, the services the other end produces come from the relays into local
//! iceoryx2 publishers.
//!
//! **Why not `iceoryx2_services_tunnel::Tunnel`.** iceoryx2's tunnel opens a publisher *and* a
//! subscriber on every service it carries, at both ends, and discovers every service of the
//! domain. vcc's QoS ([`vcc_ipc::qos`]) allows one publisher per input service (a second
//! producer is a configuration error), so next to `vcc sim-camera` the tunnel's publisher is
//! refused; and a tunnel that carries everything would carry `JointCommand`. This end therefore
//! uses the same parts of iceoryx2 with a direction per service, from the configuration:
//! * the Zenoh transport is iceoryx2's ([`ZenohBackend`] and its publish-subscribe relays:
//!   the same session, wire keys `iox2/publish_subscribe/<service hash>` and framing as
//!   `iox2 tunnel zenoh`; this end also announces the services it produces like that tunnel);
//! * the local ports are iceoryx2's untyped ports, as in iceoryx2's tunnel, on services first
//!   opened with vcc-ipc's typed [`Topic::open`] (QoS and payload type verified);
//! * the receiving end is the one producer of the service in its domain: one publisher slot.

use crate::clock::{ClockMode, restamp_on_arrival};
use crate::config::{EndPlan, TunnelConfig};
use crate::error::{Result, TunnelError};
use iceoryx2::port::LoanError;
use iceoryx2::prelude::{MessagingPattern, ipc};
use iceoryx2::service::Service as _;
use iceoryx2::service::static_config::StaticConfig;
use iceoryx2_integrations_zenoh_tunnel_backend::ZenohBackend;
use iceoryx2_services_tunnel_backend::traits::{
    Backend, Discovery, PublishSubscribeRelay, RelayBuilder, RelayFactory,
};
use iceoryx2_services_tunnel_backend::types::publish_subscribe::{
    Header, Payload, Publisher, SampleMutUninit, Subscriber,
};
use std::time::{Duration, Instant};
use vcc_ipc::msgs::{
    ControllerStatus, JointCommand, JointState, MarkerPose, StereoFeatures, StereoImages, Target,
    TrueCorners,
};
use vcc_ipc::{Domain, IpcNode, ServiceKind, Topic};

type Svc = ipc::Service;
type Relay = <ZenohBackend<Svc> as Backend<Svc>>::PublishSubscribeRelay;

/// Direction of one service at one end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Produced here: local subscriber -> Zenoh.
    Outbound,
    /// Produced at the other end: Zenoh -> local publisher.
    Inbound,
}

/// Counters of one service at one end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LaneStats {
    /// Samples forwarded.
    pub samples: u64,
    /// Payload bytes forwarded.
    pub bytes: u64,
    /// Samples refused: wrong size from the remote, no loan, or data from the remote on a
    /// service this end produces.
    pub refused: u64,
}

struct Lane {
    kind: ServiceKind,
    dir: Direction,
    relay: Relay,
    payload_size: usize,
    sub: Option<Subscriber<Svc>>,
    publisher: Option<Publisher<Svc>>,
    stats: LaneStats,
}

/// Why a loan for a sample from Zenoh was refused (the details are logged where it happens).
#[derive(Debug)]
enum LoanFail {
    /// The remote sent a payload of another size than the service's type.
    Size,
    /// Data arrived for a service this end produces.
    WrongDirection,
    /// iceoryx2 had no sample to lend.
    Loan,
}

/// Opens `M`'s service with vcc-ipc's QoS and type checks, reads its static configuration back
/// (the relay derives its wire key from it) and opens its untyped view, while the typed one
/// still holds the service.
fn open_typed<M: vcc_ipc::Message>(
    node: &IpcNode,
    domain: &Domain,
) -> Result<(StaticConfig, RawFactory)> {
    let kind = M::SERVICE;
    let _typed = Topic::<M>::open(node, domain)?;
    let name = domain.service_name(kind)?;
    let details = Svc::details(&name, domain.config(), MessagingPattern::PublishSubscribe)
        .map_err(|e| TunnelError::ServiceDetails {
            service: kind,
            reason: format!("{e:?}"),
        })?
        .ok_or(TunnelError::ServiceDetails {
            service: kind,
            reason: "the service vanished right after it was opened".to_owned(),
        })?;
    let raw = open_raw(node, kind, &details.static_details)?;
    Ok((details.static_details, raw))
}

fn open_checked(
    node: &IpcNode,
    domain: &Domain,
    kind: ServiceKind,
) -> Result<(StaticConfig, RawFactory)> {
    match kind {
        ServiceKind::StereoFeatures => open_typed::<StereoFeatures>(node, domain),
        ServiceKind::JointState => open_typed::<JointState>(node, domain),
        ServiceKind::JointCommand => open_typed::<JointCommand>(node, domain),
        ServiceKind::ControllerStatus => open_typed::<ControllerStatus>(node, domain),
        ServiceKind::Target => open_typed::<Target>(node, domain),
        ServiceKind::MarkerPose => open_typed::<MarkerPose>(node, domain),
        ServiceKind::StereoImages => open_typed::<StereoImages>(node, domain),
        ServiceKind::TrueCorners => open_typed::<TrueCorners>(node, domain),
    }
}

/// The static configurations of `kinds` as services of the domain `wire_domain` (the names the
/// relays key on, crate::config "Names on the wire"): opened with the same QoS and type in
/// shared memory of this process's own (iceoryx2 prefix `vcctw<pid>_`, no ports) and read back;
/// that scratch service is removed again when this returns.
fn wire_configs(wire_domain: &str, kinds: &[ServiceKind]) -> Result<Vec<StaticConfig>> {
    let scratch = Domain::with_prefix(wire_domain, &format!("vcctw{}_", std::process::id()))?;
    let (node, _) = vcc_ipc::create_node(&scratch, "vcc-tunnel-wire-names")?;
    kinds
        .iter()
        .map(|k| open_checked(&node, &scratch, *k).map(|(sc, _)| sc))
        .collect()
}

type RawFactory =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, Payload, Header>;

/// Opens the untyped view of a service that exists (as iceoryx2's tunnel does).
fn open_raw(node: &IpcNode, kind: ServiceKind, sc: &StaticConfig) -> Result<RawFactory> {
    let pc = sc.publish_subscribe();
    let details = pc.message_type_details();
    // SAFETY: the type details are the service's own (read from its static configuration), so
    // the untyped ports see exactly the layout the typed ports of the other processes use.
    let r = unsafe {
        node.service_builder(sc.name())
            .publish_subscribe::<Payload>()
            .user_header::<Header>()
            .__internal_set_user_header_type_details(&details.user_header)
            .__internal_set_payload_type_details(&details.payload)
            .enable_safe_overflow(pc.has_safe_overflow())
            .history_size(pc.history_size())
            .max_nodes(pc.max_nodes())
            .max_publishers(pc.max_publishers())
            .max_subscribers(pc.max_subscribers())
            .subscriber_max_buffer_size(pc.subscriber_max_buffer_size())
            .subscriber_max_borrowed_samples(pc.subscriber_max_borrowed_samples())
            .open()
    };
    r.map_err(|e| TunnelError::Port {
        what: "service",
        service: kind,
        reason: format!("{e:?}"),
    })
}

/// One running end of the tunnel.
pub struct End {
    // Dropped in this order: the ports and relays, the Zenoh session, the node.
    lanes: Vec<Lane>,
    _backend: ZenohBackend<Svc>,
    node: IpcNode,
    plan: EndPlan,
    domain: Domain,
    clock: ClockMode,
    poll: Duration,
}

impl core::fmt::Debug for End {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("End")
            .field("end", &self.plan.end.name)
            .field("domain", &self.domain.name())
            .finish()
    }
}

impl End {
    /// Opens end `name` of `cfg`: the node (`vcc-tunnel-<name>`) in the end's domain, the Zenoh
    /// session (listening/connecting as configured; a peer that is not there yet is retried by
    /// Zenoh), the services and one relay per service.
    pub fn open(cfg: &TunnelConfig, name: &str) -> Result<Self> {
        let plan = cfg.plan(name)?;
        let domain = plan.end.domain()?;
        let zcfg = plan.end.zenoh()?;
        let (node, _) = vcc_ipc::create_node(&domain, &format!("vcc-tunnel-{name}"))?;
        let backend = <ZenohBackend<Svc> as Backend<Svc>>::create(&zcfg)
            .map_err(|e| TunnelError::Backend(e.to_string()))?;
        let mut lanes = Vec::new();
        let all: Vec<(ServiceKind, Direction)> = plan
            .outbound
            .iter()
            .map(|k| (*k, Direction::Outbound))
            .chain(plan.inbound.iter().map(|k| (*k, Direction::Inbound)))
            .collect();
        let kinds: Vec<ServiceKind> = all.iter().map(|(k, _)| *k).collect();
        let wire = if domain.name() == cfg.wire_domain {
            None
        } else {
            Some(wire_configs(&cfg.wire_domain, &kinds)?)
        };
        for (i, (kind, dir)) in all.into_iter().enumerate() {
            let (sc, raw) = open_checked(&node, &domain, kind)?;
            // The local service's own configuration when its name is the wire name.
            let wire_sc = wire.as_ref().and_then(|w| w.get(i)).unwrap_or(&sc);
            let relay = backend
                .relay_builder()
                .publish_subscribe(wire_sc)
                .create()
                .map_err(|e| TunnelError::Relay {
                    service: kind,
                    reason: e.to_string(),
                })?;
            let port = |what, e: &dyn core::fmt::Debug| TunnelError::Port {
                what,
                service: kind,
                reason: format!("{e:?}"),
            };
            let (sub, publisher) = match dir {
                Direction::Outbound => {
                    let s = raw
                        .subscriber_builder()
                        .create()
                        .map_err(|e| port("subscriber", &e))?;
                    backend
                        .discovery()
                        .announce(wire_sc)
                        .map_err(|e| TunnelError::Relay {
                            service: kind,
                            reason: format!("announcement: {e}"),
                        })?;
                    (Some(s), None)
                }
                Direction::Inbound => {
                    let p = raw
                        .publisher_builder()
                        .max_loaned_samples(kind.qos().publisher_max_loaned_samples)
                        .backpressure_strategy(iceoryx2::prelude::BackpressureStrategy::DiscardData)
                        .create()
                        .map_err(|e| port("publisher", &e))?;
                    (None, Some(p))
                }
            };
            lanes.push(Lane {
                kind,
                dir,
                relay,
                payload_size: sc.publish_subscribe().message_type_details().payload.size(),
                sub,
                publisher,
                stats: LaneStats::default(),
            });
        }
        Ok(Self {
            plan,
            domain,
            node,
            clock: cfg.clock,
            poll: Duration::from_micros(cfg.poll_us),
            lanes,
            _backend: backend,
        })
    }

    /// The end's plan (name, domain, services by direction).
    pub fn plan(&self) -> &EndPlan {
        &self.plan
    }

    /// The end's vcc-ipc domain.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// Counters per service.
    pub fn stats(&self) -> Vec<(ServiceKind, Direction, LaneStats)> {
        self.lanes
            .iter()
            .map(|l| (l.kind, l.dir, l.stats))
            .collect()
    }

    /// Forwards everything pending, once, in both directions; returns the samples forwarded.
    /// A sample the remote sent with the wrong size is counted (`refused`) and dropped.
    pub fn poll_once(&mut self) -> Result<u64> {
        let mut n = 0;
        let clock = self.clock;
        for lane in &mut self.lanes {
            let kind = lane.kind;
            let fwd = |reason: String| TunnelError::Forward {
                service: kind,
                reason,
            };
            if let Some(sub) = &lane.sub {
                loop {
                    // SAFETY: the untyped subscriber of a service opened with its own type
                    // details (open_raw); the payload is handed to the relay as bytes.
                    let s = unsafe { sub.receive_custom_payload() }
                        .map_err(|e| fwd(format!("{e:?}")))?;
                    let Some(s) = s else { break };
                    let bytes = s.payload().len() as u64;
                    lane.relay.send(s).map_err(|e| fwd(e.to_string()))?;
                    lane.stats.samples += 1;
                    lane.stats.bytes += bytes;
                    n += 1;
                }
            }
            let size = lane.payload_size;
            let publisher = lane.publisher.as_ref();
            loop {
                let mut loan =
                    |len: usize| -> core::result::Result<SampleMutUninit<Svc>, LoanFail> {
                        let Some(p) = publisher else {
                            log::warn!(
                                "vcc-tunnel: {kind}: the remote sent data on a service this end produces"
                            );
                            return Err(LoanFail::WrongDirection);
                        };
                        if len != size {
                            log::warn!(
                                "vcc-tunnel: {kind}: {len} bytes from the remote, expected {size}"
                            );
                            return Err(LoanFail::Size);
                        }
                        // SAFETY: one element of the service's payload type (size checked above).
                        unsafe { p.loan_custom_payload(1) }.map_err(|e: LoanError| {
                            log::warn!("vcc-tunnel: {kind}: no sample to lend: {e:?}");
                            LoanFail::Loan
                        })
                    };
                match lane.relay.receive::<LoanFail>(&mut loan) {
                    Ok(None) => break,
                    Ok(Some(mut sample)) => {
                        let p = sample.payload_mut();
                        let len = p.len();
                        // SAFETY: CustomPayloadMarker is one byte; the slice is `len` bytes of
                        // the sample, initialised by the relay.
                        let bytes = unsafe {
                            core::slice::from_raw_parts_mut(p.as_mut_ptr().cast::<u8>(), len)
                        };
                        if clock == ClockMode::Arrival {
                            restamp_on_arrival(kind, bytes, vcc_ipc::clock::monotonic_ns());
                        }
                        sample.send().map_err(|e| fwd(format!("{e:?}")))?;
                        lane.stats.samples += 1;
                        lane.stats.bytes += len as u64;
                        n += 1;
                    }
                    Err(e) => {
                        lane.stats.refused += 1;
                        log::warn!("vcc-tunnel: {kind}: sample from the remote refused: {e}");
                        break;
                    }
                }
            }
        }
        Ok(n)
    }

    /// Polls every `poll_us` until SIGINT/SIGTERM ([`TunnelError::Terminated`] is not
    /// returned then: `Ok`) or `duration`; calls `report` every `report_every` with the
    /// counters.
    pub fn run(
        &mut self,
        duration: Option<Duration>,
        report_every: Option<Duration>,
        mut report: impl FnMut(&End),
    ) -> Result<()> {
        let t0 = Instant::now();
        let mut next = report_every.map(|d| t0 + d);
        loop {
            self.poll_once()?;
            if let (Some(at), Some(d)) = (next, report_every)
                && Instant::now() >= at
            {
                report(self);
                next = Some(at + d);
            }
            if duration.is_some_and(|d| t0.elapsed() >= d) {
                return Ok(());
            }
            match vcc_ipc::node::wait(&self.node, self.poll) {
                Ok(()) => {}
                Err(vcc_ipc::IpcError::TerminationRequested(_)) => return Ok(()),
                Err(e) => return Err(e.into()),
            }
        }
    }
}
