//! Flight modes and commands: the PX4 / ArduPilot numbers of the OFFBOARD (GUIDED) and hold
//! modes, COMMAND_LONG and MAV_CMD_DO_SET_MODE messages, and the names of MAV_RESULT codes.

use mavlink::dialects::common::{MavCmd, MavMessage, MavModeFlag, COMMAND_LONG_DATA};

use crate::config::Autopilot;

/// PX4 custom mode: main mode in bits 16..24, sub mode in bits 24..32.
pub fn px4_custom_mode(main: u8, sub: u8) -> u32 {
    ((main as u32) << 16) | ((sub as u32) << 24)
}

/// `(param2, param3)` of MAV_CMD_DO_SET_MODE and the HEARTBEAT custom_mode that confirms it.
#[derive(Debug, Clone, Copy)]
pub struct ModeNumbers {
    pub param2: f32,
    pub param3: f32,
    pub custom_mode: u32,
}

pub fn offboard_mode(a: Autopilot) -> ModeNumbers {
    match a {
        // PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6.
        Autopilot::Px4 => ModeNumbers {
            param2: 6.0,
            param3: 0.0,
            custom_mode: px4_custom_mode(6, 0),
        },
        // ArduCopter GUIDED = 4.
        Autopilot::Ardupilot => ModeNumbers {
            param2: 4.0,
            param3: 0.0,
            custom_mode: 4,
        },
    }
}

pub fn hold_mode(a: Autopilot) -> ModeNumbers {
    match a {
        // PX4 AUTO (4) . LOITER (3).
        Autopilot::Px4 => ModeNumbers {
            param2: 4.0,
            param3: 3.0,
            custom_mode: px4_custom_mode(4, 3),
        },
        // ArduCopter LOITER = 5.
        Autopilot::Ardupilot => ModeNumbers {
            param2: 5.0,
            param3: 0.0,
            custom_mode: 5,
        },
    }
}

pub fn command_long(target: (u8, u8), command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: target.0,
        target_component: target.1,
        confirmation: 0,
    })
}

pub fn set_mode_msg(target: (u8, u8), m: ModeNumbers) -> MavMessage {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    command_long(
        target,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [custom, m.param2, m.param3, 0.0, 0.0, 0.0, 0.0],
    )
}

pub(crate) fn result_name(r: u8) -> &'static str {
    match r {
        0 => "MAV_RESULT_ACCEPTED",
        1 => "MAV_RESULT_TEMPORARILY_REJECTED",
        2 => "MAV_RESULT_DENIED",
        3 => "MAV_RESULT_UNSUPPORTED",
        4 => "MAV_RESULT_FAILED",
        5 => "MAV_RESULT_IN_PROGRESS",
        6 => "MAV_RESULT_CANCELLED",
        _ => "MAV_RESULT_other",
    }
}
