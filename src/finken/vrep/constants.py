"""The V-REP 3 constants the scripts use, with V-REP 3.2's values (``v_repConst.h``).

They are set as globals in every script's state, as V-REP did. ``sim_call_type`` and
``sim_current_script_id`` are not constants: they are rewritten before every call
(:mod:`finken.vrep.script`). Constants of the UI families that only feed calls finken
ignores (drawing and particle objects, dialogs, custom UIs) read as 0; any other
unknown ``sim_…`` name is an error naming it (:mod:`finken.vrep.api`).
"""

from __future__ import annotations

__all__ = [
    "ACTUATION",
    "CALL_NAMES",
    "CLEANUP",
    "CONSTANTS",
    "INITIALIZATION",
    "PROGRAM_VERSION",
    "SENSING",
    "UI_CONSTANT_PREFIXES",
]

INITIALIZATION, CLEANUP, ACTUATION, SENSING = 0, 1, 2, 3
CALL_NAMES = {INITIALIZATION: "initialization", CLEANUP: "cleanup", ACTUATION: "actuation", SENSING: "sensing"}

#: ``simGetIntegerParameter(sim_intparam_program_version)``: the scenes' V-REP, 3.2.1.
PROGRAM_VERSION = 30201

_SIMULATION_ADVANCING = 0x10

CONSTANTS: dict[str, int] = {
    # the child-script call protocol
    "sim_childscriptcall_initialization": INITIALIZATION,
    "sim_childscriptcall_cleanup": CLEANUP,
    "sim_childscriptcall_actuation": ACTUATION,
    "sim_childscriptcall_sensing": SENSING,
    "sim_childscriptcall_threaded": 4,
    "sim_mainscriptcall_initialization": 0,
    "sim_mainscriptcall_cleanup": 1,
    "sim_mainscriptcall_regular": 2,
    # special handles
    "sim_handle_all": -2,
    "sim_handle_all_except_explicit": -3,
    "sim_handle_self": -4,
    "sim_handle_main_script": -5,
    "sim_handle_tree": -6,
    "sim_handle_chain": -7,
    "sim_handle_single": -8,
    "sim_handle_default": -9,
    "sim_handle_all_except_self": -10,
    "sim_handle_parent": -11,
    "sim_handle_scene": -12,
    # object types (V-REP 3 names them sim_object_*_type)
    "sim_object_shape_type": 0,
    "sim_object_joint_type": 1,
    "sim_object_graph_type": 2,
    "sim_object_camera_type": 3,
    "sim_object_dummy_type": 4,
    "sim_object_proximitysensor_type": 5,
    "sim_object_path_type": 8,
    "sim_object_visionsensor_type": 9,
    "sim_object_volume_type": 10,
    "sim_object_mill_type": 11,
    "sim_object_forcesensor_type": 12,
    "sim_object_light_type": 13,
    "sim_object_mirror_type": 14,
    # proximity sensor subtypes
    "sim_proximitysensor_pyramid_subtype": 30,
    "sim_proximitysensor_cylinder_subtype": 31,
    "sim_proximitysensor_disc_subtype": 32,
    "sim_proximitysensor_cone_subtype": 33,
    "sim_proximitysensor_ray_subtype": 34,
    # simulator messages (simGetSimulatorMessage never has one here)
    "sim_message_ui_button_state_change": 0,
    "sim_message_object_selection_changed": 2,
    "sim_message_model_loaded": 4,
    "sim_message_keypress": 6,
    "sim_message_bannerclicked": 7,
    # error reporting
    "sim_api_error_report": 1,
    "sim_api_error_output": 2,
    "sim_api_warning_output": 4,
    # parameters
    "sim_intparam_program_version": 1,
    "sim_floatparam_rand": 0,
    "sim_floatparam_simulation_time_step": 1,
    # simulation states
    "sim_simulation_stopped": 0x00,
    "sim_simulation_paused": 0x08,
    "sim_simulation_advancing": _SIMULATION_ADVANCING,
    "sim_simulation_advancing_firstafterstop": _SIMULATION_ADVANCING | 0x00,
    "sim_simulation_advancing_running": _SIMULATION_ADVANCING | 0x01,
    "sim_simulation_advancing_lastbeforepause": _SIMULATION_ADVANCING | 0x03,
    "sim_simulation_advancing_firstafterpause": _SIMULATION_ADVANCING | 0x04,
    "sim_simulation_advancing_abouttostop": _SIMULATION_ADVANCING | 0x05,
    "sim_simulation_advancing_lastbeforestop": _SIMULATION_ADVANCING | 0x06,
}

#: Constants of these families only feed UI calls finken ignores: they read as 0.
UI_CONSTANT_PREFIXES = (
    "sim_drawing_",
    "sim_particle_",
    "sim_dlgstyle_",
    "sim_dlgret_",
    "sim_buttonproperty_",
    "sim_ui_",
    "sim_banner_",
)
