"""What an importer hands back: the recording folder it wrote, what it found wrong in the source, a summary."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from jawgauge.recording import FORMAT, DriveStream, JawStream, Recording, write_recording

__all__ = ["Glitch", "ImportResult", "write_imported"]


@dataclass(frozen=True)
class Glitch:
    """A stretch of samples that is not what the test intended."""

    kind: str
    first_sample: int
    last_sample: int
    t_first_s: float
    t_last_s: float
    size_deg: float
    description: str

    def to_json(self) -> dict:
        """Plain data for meta.json's ``glitches`` list."""
        return {
            "kind": self.kind,
            "first_sample": self.first_sample,
            "last_sample": self.last_sample,
            "t_first_s": self.t_first_s,
            "t_last_s": self.t_last_s,
            "size_deg": self.size_deg,
            "description": self.description,
        }


@dataclass(frozen=True)
class ImportResult:
    """What an importer wrote: the folder, its meta.json and a one-line summary."""

    path: Path
    meta: dict
    n_samples: int
    glitches: tuple[Glitch, ...] = ()
    trimmed_samples: int = 0
    warnings: tuple[str, ...] = field(default=())

    def summary(self) -> str:
        """The one line ``jawgauge import`` prints."""
        m = self.meta
        dur = m.get("duration_s", float("nan"))
        if m.get("source_format") == "mrd":
            tr = m["transmission"]
            glitch = f"{len(self.glitches)} glitch(es)" + (f", {self.trimmed_samples} samples trimmed" if self.trimmed_samples else (", kept" if self.glitches else ""))
            return f"import mrd: {self.path.name}: {self.n_samples} samples, {dur:.3f} s, jaw/spindle gain {tr['jaw_per_motor']:.4f} (estimated), {glitch}"
        units = m.get("units", {})
        what = f", position in {units['motor_angle_deg'].split(':')[0]}, force in {units['motor_current_A'].split(':')[0]} (see meta.json units)" if units else ""
        return f"import {m.get('source_format')}: {self.path.name}: {self.n_samples} samples, {dur:.3f} s{what}"


def write_imported(out_dir, meta: dict, drive: DriveStream, jaw: JawStream, *, overwrite: bool = False,
                   glitches=(), trimmed_samples: int = 0, warnings=()) -> ImportResult:
    """Write an importer's streams as a recording folder, whole or not at all, and say what was written."""
    write_recording(out_dir, Recording(meta=meta, drive=drive, jaw=jaw), overwrite=overwrite)
    return ImportResult(Path(out_dir), {"format": FORMAT, **meta}, int(len(drive)), tuple(glitches), int(trimmed_samples), tuple(warnings))
