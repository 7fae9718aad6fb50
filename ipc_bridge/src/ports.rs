//! Typed services, publishers and subscribers over iceoryx2 (0.9.3), with the shared QoS.
//!
//! Real-time use (measured for 0.9.3, `tests/no_alloc.rs`): [`Publisher::publish`] (loan, write,
//! send) and [`Subscriber::receive`] (receive, copy out, release) do not allocate in steady
//! state. Connections to new peers are built lazily inside send/receive and do allocate: open all
//! ports, exchange a sample and call `update_connections` before arming a real-time loop.
//! Ports are single-threaded (`ipc::Service`): one per thread.

use crate::error::{IpcError, Result};
use crate::msgs::Message;
use crate::node::IpcNode;
use crate::qos::Qos;
use crate::services::{Domain, ServiceKind};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{BackpressureStrategy, CallbackProgression, PortFactory, ipc};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use std::time::Duration;

type Factory<M> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, M, ()>;

/// How long [`Topic::open`] retries a transient failure (a peer creating or removing the
/// service at the same moment), 10 ms apart. One attempt on a service that looks half-created
/// can itself wait iceoryx2's `creation_timeout` (500 ms).
pub const OPEN_BUDGET: Duration = Duration::from_secs(2);

/// A publish-subscribe service carrying `M`, opened (or created) with the shared QoS.
pub struct Topic<M: Message> {
    factory: Factory<M>,
}

impl<M: Message> core::fmt::Debug for Topic<M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Topic")
            .field("service", &M::SERVICE)
            .finish()
    }
}

fn transient(e: &PublishSubscribeOpenOrCreateError) -> bool {
    matches!(
        e,
        PublishSubscribeOpenOrCreateError::SystemInFlux
            | PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IsMarkedForDestruction
                    | PublishSubscribeOpenError::HangsInCreation
                    | PublishSubscribeOpenError::DoesNotExist
                    | PublishSubscribeOpenError::ServiceInCorruptedState
            )
            | PublishSubscribeOpenOrCreateError::PublishSubscribeCreateError(
                PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance
                    | PublishSubscribeCreateError::AlreadyExists
                    | PublishSubscribeCreateError::HangsInCreation
            )
    )
}

/// Checks an opened service's static configuration against the QoS definition and `M`.
fn verify<M: Message>(factory: &Factory<M>) -> Result<()> {
    let service = M::SERVICE;
    let q = service.qos();
    let sc = factory.static_config();
    let found = Qos {
        safe_overflow: sc.has_safe_overflow(),
        history_size: sc.history_size(),
        subscriber_max_buffer_size: sc.subscriber_max_buffer_size(),
        subscriber_max_borrowed_samples: sc.subscriber_max_borrowed_samples(),
        max_publishers: sc.max_publishers(),
        max_subscribers: sc.max_subscribers(),
        max_nodes: sc.max_nodes(),
        publisher_max_loaned_samples: q.publisher_max_loaned_samples,
    };
    if let Some((field, expected, found)) = q.first_difference(&found) {
        return Err(IpcError::QosMismatch {
            service,
            field,
            expected,
            found,
        });
    }
    let payload = &sc.message_type_details().payload;
    let name = payload.type_name().as_bytes_const();
    if name != M::TYPE_NAME.as_bytes() {
        return Err(IpcError::PayloadTypeMismatch {
            service,
            expected: M::TYPE_NAME,
            found: crate::error::intern(&String::from_utf8_lossy(name)),
        });
    }
    for (field, expected, found) in [
        ("payload_size", core::mem::size_of::<M>(), payload.size()),
        (
            "payload_alignment",
            core::mem::align_of::<M>(),
            payload.alignment(),
        ),
    ] {
        if expected != found {
            return Err(IpcError::QosMismatch {
                service,
                field,
                expected: expected as u64,
                found: found as u64,
            });
        }
    }
    Ok(())
}

impl<M: Message> Topic<M> {
    /// Opens `M`'s service in `domain`, creating it with [`crate::qos::Qos::of`] if it does not
    /// exist, and verifies it (below).
    ///
    /// * The domain's files are checked first ([`crate::files::check_domain_files`]): a broken
    ///   or foreign file is reported by name ([`IpcError::UnusableFile`]), never waited on.
    /// * Transient failures (a peer creating or removing the service at the same moment) are
    ///   retried for up to [`OPEN_BUDGET`]; `IncompatibleTypes` (another message version) is
    ///   not. If they persist, the files are checked again so that a file that broke meanwhile
    ///   is named; otherwise iceoryx2's reason is returned.
    /// * The opened service's static configuration must equal the QoS definition in every
    ///   service setting and carry `M` (type name, size, alignment): a service created first by
    ///   a process with other settings is refused with [`IpcError::QosMismatch`] (or
    ///   [`IpcError::PayloadTypeMismatch`]), naming the service and the setting.
    pub fn open(node: &IpcNode, domain: &Domain) -> Result<Self> {
        crate::files::check_domain_files(domain)?;
        let name = domain.service_name(M::SERVICE)?;
        let q = M::SERVICE.qos();
        let t0 = std::time::Instant::now();
        loop {
            let r = node
                .service_builder(&name)
                .publish_subscribe::<M>()
                .enable_safe_overflow(q.safe_overflow)
                .history_size(q.history_size)
                .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
                .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
                .max_publishers(q.max_publishers)
                .max_subscribers(q.max_subscribers)
                .max_nodes(q.max_nodes)
                .open_or_create();
            match r {
                Ok(factory) => {
                    verify(&factory)?;
                    return Ok(Self { factory });
                }
                Err(e) if transient(&e) && t0.elapsed() < OPEN_BUDGET => {
                    std::thread::sleep(Duration::from_millis(10));
                }
                Err(cause) => {
                    if transient(&cause) {
                        crate::files::check_domain_files(domain)?;
                    }
                    return Err(IpcError::ServiceOpen {
                        service: M::SERVICE,
                        cause,
                    });
                }
            }
        }
    }

    /// A publisher with the shared QoS (never blocks: `DiscardData` backpressure, and the
    /// services overflow safely anyway).
    pub fn publisher(&self) -> Result<Publisher<M>> {
        let q = M::SERVICE.qos();
        let inner = self
            .factory
            .publisher_builder()
            .max_loaned_samples(q.publisher_max_loaned_samples)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|cause| IpcError::PublisherCreate {
                service: M::SERVICE,
                cause,
            })?;
        Ok(Publisher { inner })
    }

    /// A subscriber with the given buffer size (`None` = the service's maximum; a real-time
    /// consumer that keeps only the newest sample may ask for 1).
    pub fn subscriber(&self, buffer: Option<usize>) -> Result<Subscriber<M>> {
        let mut b = self.factory.subscriber_builder();
        if let Some(n) = buffer {
            b = b.buffer_size(n);
        }
        let inner = b.create().map_err(|cause| IpcError::SubscriberCreate {
            service: M::SERVICE,
            cause,
        })?;
        Ok(Subscriber { inner })
    }

    /// Publishers currently registered (a dead producer's stays until its node is cleaned up).
    pub fn number_of_publishers(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }

    /// Whether the publisher `id` is registered on the service (a dead producer's stays until
    /// its node is cleaned up). Reads the service's publisher list; no allocation.
    pub fn has_publisher(&self, id: PublisherId) -> bool {
        let mut found = false;
        self.factory.dynamic_config().list_publishers(|p| {
            if p.publisher_id.value() == id.0 {
                found = true;
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        found
    }

    /// Subscribers currently registered.
    pub fn number_of_subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// The service's kind.
    pub fn kind(&self) -> ServiceKind {
        M::SERVICE
    }

    /// The iceoryx2 port factory (for ports with their own sample handling, such as the
    /// zero-copy image ports of [`crate::msgs::images`]).
    pub(crate) fn factory(&self) -> &Factory<M> {
        &self.factory
    }
}

/// A typed publisher.
pub struct Publisher<M: Message> {
    inner: iceoryx2::port::publisher::Publisher<ipc::Service, M, ()>,
}

impl<M: Message> core::fmt::Debug for Publisher<M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Publisher")
            .field("service", &M::SERVICE)
            .finish()
    }
}

impl<M: Message> Publisher<M> {
    /// Publishes a copy of `msg` (loan, write, send); returns the number of subscribers reached.
    pub fn publish(&self, msg: &M) -> Result<usize> {
        let sample = self.inner.loan_uninit().map_err(IpcError::Loan)?;
        let sample = sample.write_payload(*msg);
        sample.send().map_err(IpcError::Send)
    }

    /// Connects to subscribers that appeared since the last call (allocates; call before arming
    /// a real-time loop, not inside it).
    pub fn update_connections(&self) -> Result<()> {
        self.inner
            .update_connections()
            .map_err(IpcError::Connection)
    }
}

/// The id of the publisher a sample came from (changes when a producer restarts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PublisherId(pub u128);

/// A sample copied out of shared memory, with its origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Received<M> {
    /// The payload, copied (validate this copy, never the shared memory).
    pub msg: M,
    /// The publisher it came from.
    pub origin: PublisherId,
}

/// A typed subscriber.
pub struct Subscriber<M: Message> {
    inner: iceoryx2::port::subscriber::Subscriber<ipc::Service, M, ()>,
}

impl<M: Message> core::fmt::Debug for Subscriber<M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Subscriber")
            .field("service", &M::SERVICE)
            .finish()
    }
}

impl<M: Message> Subscriber<M> {
    /// The oldest buffered sample, copied out (the shared-memory sample is released before this
    /// returns), or `None`.
    pub fn receive(&self) -> Result<Option<Received<M>>> {
        match self.inner.receive().map_err(IpcError::Receive)? {
            Some(sample) => Ok(Some(Received {
                msg: *sample.payload(),
                origin: PublisherId(sample.origin().value()),
            })),
            None => Ok(None),
        }
    }

    /// Drains the buffer and returns the newest sample (and how many older ones were skipped).
    pub fn receive_latest(&self) -> Result<Option<(Received<M>, usize)>> {
        let mut latest = None;
        let mut skipped = 0usize;
        while let Some(r) = self.receive()? {
            if latest.is_some() {
                skipped += 1;
            }
            latest = Some(r);
        }
        Ok(latest.map(|r| (r, skipped)))
    }

    /// Connects to publishers that appeared since the last call (allocates; see the module docs).
    pub fn update_connections(&self) -> Result<()> {
        self.inner
            .update_connections()
            .map_err(IpcError::Connection)
    }

    /// The subscriber's buffer size.
    pub fn buffer_size(&self) -> usize {
        self.inner.buffer_size()
    }
}
