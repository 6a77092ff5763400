"""LCM message types of this package.

``mocap_frame_t.py`` is generated from ``handover_mocap_frame_t.lcm`` (package
``handover_lcm``) by ``lcm-gen -p`` of the ``lcm`` package (pinned in the ``dev`` extra); the
generated code needs only the standard library, so the ``lcm`` package is not needed at run
time. Regenerate with::

    cd handover_drake/hardware/lcmtypes && lcm-gen -p --ppath . handover_mocap_frame_t.lcm \
        && mv handover_lcm/mocap_frame_t.py . && rm -r handover_lcm
"""

from handover_drake.hardware.lcmtypes.mocap_frame_t import mocap_frame_t

__all__ = ["mocap_frame_t"]
