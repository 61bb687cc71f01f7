"""The sim's patched CDR templates are byte for byte what rclpy serializes from the messages."""

import numpy as np
from rclpy.serialization import serialize_message

from ked_twin.nodes import messages as msgs


def test_templates_equal_the_serialized_messages():
    rng = np.random.default_rng(5)
    imu, js = msgs.imu_template(), msgs.joint_state_template()
    for t in [0.0, 1.0 - 1e-10, 1797280000.123456789, *rng.uniform(0, 2e9, 200)]:
        a, p0, p1, v0, v1 = rng.normal(0, 1e3, 5)
        assert imu.pack(t, a) == bytes(serialize_message(msgs.imu(t, a)))
        assert js.pack(t, p0, p1, v0, v1) == bytes(serialize_message(
            msgs.joint_state(t, (p0, p1), (v0, v1))))
