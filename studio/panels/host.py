"""What a panel reaches of the running studio: the protocol ``studio.app.Studio`` meets.

The app builds the panels and they call back into it. Typed against this protocol rather than
the app, a panel depends on the few things it uses (the server, the shared state, the scene and
the app's actions), and the app stays above its panels instead of forming a circle with them.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Protocol

if TYPE_CHECKING:
    from pathlib import Path

    import viser

    from studio.jobs import Job
    from studio.scene import SceneView
    from studio.state import StudioState


class TimelineControl(Protocol):
    """The timeline as other panels move it."""

    def reset_range(self, keep_frame: bool = False) -> None: ...


class PanelHost(Protocol):
    """The studio as its panels see it."""

    server: viser.ViserServer
    state: StudioState
    scene: SceneView
    timeline: TimelineControl

    def set_status(self, text: str) -> None: ...

    def refresh_guide(self) -> None: ...

    def notify(self, client: viser.ClientHandle | None, title: str, body: str, kind: str = "info") -> None: ...

    def guarded(self, action: str, fn: Callable[[], Any], client: viser.ClientHandle | None = None) -> Any: ...

    def run_job(self, name: str, fn: Callable[..., Any], client: viser.ClientHandle | None = None,
                on_done: Callable[[Any, BaseException | None], None] | None = None) -> Job | None: ...

    def redraw(self) -> None: ...

    def refresh_all(self) -> None: ...

    def after_pipeline_change(self, status: str) -> None: ...

    def open_clip(self, path: Path, client: viser.ClientHandle | None, mot_path: Path | None = None,
                  rise_index: int | None = None) -> None: ...

    def open_session(self, path: Path, client: viser.ClientHandle | None) -> None: ...

    def switch_robot(self, robot_id: str, client: viser.ClientHandle | None) -> Job | None: ...

    def save_in_background(self, path: Path, client: viser.ClientHandle | None) -> None: ...
