//! A subscriber on every recorded topic (the topic table is clearance-recording's).

use crate::receive::{Drain, TopicSub};
use clearance_recording::topics::{visit_last_first, Recorded, TopicVisitor};
use iceoryx2::prelude::*;

/// A subscriber on every topic, each tagged with its index in `topics()`. Created last topic
/// first, so that once the ArmState subscriber is visible (acquire's `wait_for_subscribers`),
/// every downstream topic is already subscribed.
pub fn subscribe_all<S: iceoryx2::service::Service + 'static>(
    node: &Node<S>,
) -> clearance_runtime::Result<Vec<Box<dyn Drain>>> {
    struct Open<'a, S: iceoryx2::service::Service> {
        node: &'a Node<S>,
        out: Vec<Box<dyn Drain>>,
    }
    impl<S: iceoryx2::service::Service + 'static> TopicVisitor for Open<'_, S> {
        type Error = clearance_runtime::RuntimeError;
        fn visit<T: Recorded>(&mut self, index: usize) -> Result<(), Self::Error> {
            self.out
                .push(Box::new(TopicSub::<S, T>::open(self.node, index)?));
            Ok(())
        }
    }
    let mut open = Open {
        node,
        out: Vec::new(),
    };
    visit_last_first(&mut open)?;
    open.out.reverse();
    Ok(open.out)
}
