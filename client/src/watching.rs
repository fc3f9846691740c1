//! What a client watches besides the status: the telemetry and the daemon's events, over iceoryx2
//! or through a gate connection of their own.

use std::cell::RefCell;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use softfinger_shared::Telemetry;

use crate::{ClientError, GateLink, interruptible};

/// A stream of the hand's telemetry samples (`Hand::telemetry`).
pub struct TelemetryStream {
    source: TelemetrySource,
}

enum TelemetrySource {
    Ipc(Subscriber<ipc::Service, Telemetry, ()>),
    Gate(Box<RefCell<GateLink>>),
}

impl TelemetryStream {
    pub(crate) fn over_ipc(subscriber: Subscriber<ipc::Service, Telemetry, ()>) -> Self {
        Self { source: TelemetrySource::Ipc(subscriber) }
    }

    pub(crate) fn through_gate(link: GateLink) -> Self {
        Self { source: TelemetrySource::Gate(Box::new(RefCell::new(link))) }
    }

    /// Most samples kept unread; a reader away longer loses the oldest.
    pub fn buffer_size(&self) -> usize {
        match &self.source {
            TelemetrySource::Ipc(subscriber) => subscriber.buffer_size(),
            TelemetrySource::Gate(_) => crate::gate_link::TELEMETRY_KEPT,
        }
    }

    /// The oldest sample not received yet, without waiting.
    pub fn receive(&self) -> Result<Option<Telemetry>, ClientError> {
        match &self.source {
            TelemetrySource::Ipc(subscriber) => {
                Ok(subscriber.receive().map_err(crate::ipc("telemetry"))?.map(|sample| *sample.payload()))
            }
            TelemetrySource::Gate(link) => link.borrow_mut().telemetry(),
        }
    }
}

/// The daemon's events (`softfinger_shared::event`).
pub struct Events {
    source: EventSource,
}

enum EventSource {
    Ipc(Box<Listener<ipc::Service>>),
    Gate(Box<RefCell<GateLink>>),
}

impl Events {
    pub(crate) fn over_ipc(listener: Listener<ipc::Service>) -> Self {
        Self { source: EventSource::Ipc(Box::new(listener)) }
    }

    pub(crate) fn through_gate(link: GateLink) -> Self {
        Self { source: EventSource::Gate(Box::new(RefCell::new(link))) }
    }

    /// Waits up to `timeout` for events; returns the ids that arrived (empty on timeout).
    pub fn wait(&self, timeout: Duration) -> Result<Vec<usize>, ClientError> {
        match &self.source {
            EventSource::Ipc(listener) => {
                let mut ids = Vec::new();
                interruptible(listener.timed_wait(|activation| ids.push(activation.id.as_value()), timeout))
                    .map_err(crate::ipc("events"))?;
                Ok(ids)
            }
            EventSource::Gate(link) => link.borrow_mut().events(timeout),
        }
    }

    /// The events that have arrived, without waiting.
    pub fn try_wait(&self) -> Result<Vec<usize>, ClientError> {
        match &self.source {
            EventSource::Ipc(listener) => {
                let mut ids = Vec::new();
                listener.try_wait(|activation| ids.push(activation.id.as_value())).map_err(crate::ipc("events"))?;
                Ok(ids)
            }
            EventSource::Gate(link) => link.borrow_mut().events(Duration::ZERO),
        }
    }
}
