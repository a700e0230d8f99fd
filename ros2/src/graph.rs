//! The bridge's side of the ROS 2 graph: one node, its QoS and its topics (docs/BRIDGE.md,
//! "ROS 2"). Everything is published latest value: reliable, keep last 1, volatile; the URDFs
//! transient local, so a node that starts later (robot_state_publisher, RViz2) still gets them.

use anyhow::{anyhow, Result};
use std::time::Duration;

use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::QosProfile;
use ros2_client::{Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions};
use ros2_client::{Publisher, Subscription};
use serde::Serialize;

use crate::msgs::*;

/// Latest value: a slow subscriber gets the newest sample, never a queue.
fn latest_qos(durability: Durability) -> QosProfile {
    QosProfile::publisher_default()
        .durability(durability)
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(10)),
        })
        .history(History::KeepLast { depth: 1 })
}

/// The node and the way to add topics to it.
pub struct Graph {
    pub node: Node,
    _context: Context,
}

impl Graph {
    pub fn new(domain_id: u16, name: &str) -> Result<Graph> {
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|e| anyhow!("starting DDS on domain {domain_id}: {e:?}"))?;
        let node_name =
            NodeName::new("/", name).map_err(|e| anyhow!("ROS 2 node name `{name}`: {e:?}"))?;
        let node = context
            .new_node(node_name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| anyhow!("creating the ROS 2 node: {e:?}"))?;
        // No spinner: the graph lists the node without one, and its /clock reader (typed
        // builtin_interfaces/Time) would give /clock a second type beside this bridge's.
        Ok(Graph {
            node,
            _context: context,
        })
    }

    fn topic(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic> {
        let (ns, base) = topic.rsplit_once('/').unwrap_or(("", topic));
        let ns = if ns.is_empty() { "/" } else { ns };
        let name = Name::new(ns, base).map_err(|e| anyhow!("topic name `{topic}`: {e:?}"))?;
        self.node
            .create_topic(&name, MessageTypeName::new(pkg, ty), qos)
            .map_err(|e| anyhow!("topic {topic}: {e:?}"))
    }

    /// A publisher of `pkg/msg/ty` on `topic` (absolute, e.g. `/uam/leader/odom`).
    pub fn publisher<M: Serialize>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
    ) -> Result<Publisher<M>> {
        self.publisher_with(topic, pkg, ty, Durability::Volatile)
    }

    /// The same, transient local (late joiners get the last sample).
    pub fn latched<M: Serialize>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
    ) -> Result<Publisher<M>> {
        self.publisher_with(topic, pkg, ty, Durability::TransientLocal)
    }

    fn publisher_with<M: Serialize>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        d: Durability,
    ) -> Result<Publisher<M>> {
        let qos = latest_qos(d);
        let t = self.topic(topic, pkg, ty, &qos)?;
        self.node
            .create_publisher(&t, Some(qos))
            .map_err(|e| anyhow!("publisher {topic}: {e:?}"))
    }

    /// A subscription to `pkg/msg/ty` on `topic` (best effort: it matches any publisher).
    pub fn subscription<M: 'static>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
    ) -> Result<Subscription<M>> {
        let qos = QosProfile::subscription_default();
        let t = self.topic(topic, pkg, ty, &qos)?;
        self.node
            .create_subscription(&t, Some(qos))
            .map_err(|e| anyhow!("subscription {topic}: {e:?}"))
    }
}

/// One vehicle's topics, under `/uam/<role>/`.
pub struct VehicleTopics {
    pub odom: Publisher<Odometry>,
    pub joints: Publisher<JointState>,
    pub wrench: Publisher<WrenchStamped>,
    pub rotors: Publisher<JointState>,
    pub command_wrench: Publisher<WrenchStamped>,
    pub command_joints: Publisher<JointState>,
    pub description: Publisher<StringMsg>,
}

impl VehicleTopics {
    pub fn new(g: &mut Graph, role: &str) -> Result<VehicleTopics> {
        let t = |leaf: &str| format!("/uam/{role}/{leaf}");
        Ok(VehicleTopics {
            odom: g.publisher(&t("odom"), "nav_msgs", "Odometry")?,
            joints: g.publisher(&t("joint_states"), "sensor_msgs", "JointState")?,
            wrench: g.publisher(&t("gripper_wrench"), "geometry_msgs", "WrenchStamped")?,
            rotors: g.publisher(&t("rotor_speeds"), "sensor_msgs", "JointState")?,
            command_wrench: g.publisher(&t("command/wrench"), "geometry_msgs", "WrenchStamped")?,
            command_joints: g.publisher(&t("command/joints"), "sensor_msgs", "JointState")?,
            description: g.latched(&t("robot_description"), "std_msgs", "String")?,
        })
    }
}
