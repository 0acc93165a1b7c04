"""The EGM/UDP robot link: the service is the EGM sensor (UDP server) for one arm."""

from __future__ import annotations

from dataclasses import replace

from forceplan.adapters.egm.axes import from_abb_axes, to_abb_axes
from forceplan.adapters.egm.messages import RobotFeedback
from forceplan.adapters.egm.transport import EgmSensorEndpoint
from forceplan.service.runtime.links import FloatArray, LinkSettings, register_link


class EgmLink:
    """One arm over EGM: replies go to the robot's source address (see forceplan.adapters.egm)."""

    def __init__(self, settings: LinkSettings) -> None:
        self._settings = settings
        self._endpoint: EgmSensorEndpoint | None = None
        self._coupled = settings.j23_coupled

    @property
    def name(self) -> str:
        return f"egm://{self._settings.host}:{self._settings.port}/{self._settings.arm}"

    async def open(self) -> None:
        if self._endpoint is None:
            self._endpoint = await EgmSensorEndpoint.open(self._settings.host, self._settings.port)

    async def close(self) -> None:
        if self._endpoint is not None:
            self._endpoint.close()
            self._endpoint = None

    async def next_feedback(self, timeout: float | None) -> RobotFeedback | None:
        if self._endpoint is None:
            raise RuntimeError(f"{self.name}: link not open")
        feedback = await self._endpoint.next_feedback(timeout)
        if feedback is None or not self._coupled:
            return feedback
        planned = feedback.planned_joints
        return replace(
            feedback,
            joints=from_abb_axes(feedback.joints, j23_coupled=True),
            planned_joints=None if planned is None else from_abb_axes(planned, j23_coupled=True),
        )

    def send_joint_target(self, joints: FloatArray, joint_speeds: FloatArray | None) -> bool:
        if self._endpoint is None:
            return False
        coupled = self._coupled
        return self._endpoint.send_command(
            joints=to_abb_axes(joints, j23_coupled=coupled),
            joint_speeds=None
            if joint_speeds is None
            else to_abb_axes(joint_speeds, j23_coupled=coupled),
        )

    def send_pose_target(
        self, position: FloatArray, quaternion: FloatArray, cartesian_speeds: FloatArray | None
    ) -> bool:
        if self._endpoint is None:
            return False
        return self._endpoint.send_command(
            position=position, quaternion=quaternion, cartesian_speeds=cartesian_speeds
        )

    def drops(self) -> dict[str, int]:
        if self._endpoint is None:
            return {}
        return self._endpoint.drops

    def arrival_time(self) -> float | None:
        return None if self._endpoint is None else self._endpoint.latest_arrival_perf


register_link("egm", EgmLink)
