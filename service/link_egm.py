"""The EGM/UDP robot link: the service is the EGM sensor (UDP server) for one arm."""

from __future__ import annotations

from adapters.egm.messages import RobotFeedback
from adapters.egm.transport import EgmSensorEndpoint
from service.links import FloatArray, LinkSettings, register_link


class EgmLink:
    """One arm over EGM: replies go to the robot's source address (see adapters.egm)."""

    def __init__(self, settings: LinkSettings) -> None:
        self._settings = settings
        self._endpoint: EgmSensorEndpoint | None = None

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
        return await self._endpoint.next_feedback(timeout)

    def send_joint_target(self, joints: FloatArray, joint_speeds: FloatArray | None) -> bool:
        if self._endpoint is None:
            return False
        return self._endpoint.send_command(joints=joints, joint_speeds=joint_speeds)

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
