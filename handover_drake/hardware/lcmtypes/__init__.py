"""LCM message types of this package.

``mocap_frame_t.py`` is generated from ``handover_mocap_frame_t.lcm`` (package
``handover_lcm``) by ``lcm-gen -p`` of the ``lcm`` package (pinned in the ``dev`` extra); the
generated code needs only the standard library, so the ``lcm`` package is not needed at run
time. Regenerate with::

    cd handover_drake/hardware/lcmtypes && lcm-gen -p --ppath . handover_mocap_frame_t.lcm \
        && mv handover_lcm/mocap_frame_t.py . && rm -r handover_lcm
"""

from handover_drake.hardware.lcmtypes.mocap_frame_t import mocap_frame_t


def _copy_by_codec(message, memo=None):
    """A deep copy through the message's own encoding (about twice as fast as the generic
    ``copy.deepcopy``, which Drake's Python-serialized LCM subscriber calls for every
    message it stores)."""
    return type(message).decode(message.encode())


mocap_frame_t.__deepcopy__ = _copy_by_codec
