# A post-processing script for Cura's PostProcessingPlugin ("Extensions > Post Processing > Modify
# G-Code"): paints the sliced G-code for a mixing hotend with `fusedep paint --in-place`.
#
# Install: copy this file into Cura's scripts folder (Help > Show Configuration Folder, then its
# "scripts" folder; on Linux ~/.local/share/cura/<version>/scripts/), restart Cura and add
# "fusedep paint" in Modify G-Code. Settings: the fusedep program, an options file (JSON, as
# `fusedep paint --config`; docs/paint.md) and the colour source. The colour source "tool" paints
# a multi-material slice by extruder, each extruder in the colour of its material in Cura (Cura's
# G-code header names materials, not colours, so the script passes them on the command line).
#
# The plugin hands the script the G-code as a list of pieces (the header, the start code, one per
# layer); the script writes them to a temporary file, runs fusedep on it and returns the painted
# text cut again before every ";LAYER:" line, so scripts after it still see one piece per layer.
import json
import os
import subprocess
import tempfile

try:  # inside Cura
    from ..Script import Script
except (ImportError, ValueError):  # outside Cura (tests): a Script module on the path
    from Script import Script


def cura_tool_colours():
    """The colour of each extruder's material in Cura ("#rrggbb"), or [] outside Cura."""
    try:
        from cura.CuraApplication import CuraApplication
        stack = CuraApplication.getInstance().getGlobalContainerStack()
        return [e.material.getMetaDataEntry("color_code", "") for e in stack.extruderList]
    except Exception:  # noqa: BLE001 - not in Cura, or no printer: no colours
        return []


def split_layers(text):
    """The text cut before every ";LAYER:" line: the part before the first, then one per layer."""
    pieces, start = [], 0
    for line_start in _line_starts(text):
        if text.startswith(";LAYER:", line_start) and line_start > start:
            pieces.append(text[start:line_start])
            start = line_start
    pieces.append(text[start:])
    return pieces


def _line_starts(text):
    yield 0
    at = text.find("\n")
    while at != -1:
        yield at + 1
        at = text.find("\n", at + 1)


def paint_command(program, config, colour, tool_colours, path):
    """The fusedep command line for one G-code file."""
    args = [program, "paint", "--in-place"]
    if config:
        args += ["--config", config]
    if colour == "tool" and any(tool_colours):
        args += ["--color", "tool:" + ",".join(tool_colours)]
    elif colour:
        args += ["--color", colour]
    return args + [path]


class FusedepPaint(Script):
    def getSettingDataString(self):
        return json.dumps({
            "name": "fusedep paint",
            "key": "FusedepPaint",
            "metadata": {},
            "version": 2,
            "settings": {
                "program": {
                    "label": "fusedep program",
                    "description": "The fusedep executable (a path, or a name on PATH).",
                    "type": "str",
                    "default_value": "fusedep",
                },
                "config": {
                    "label": "Options file",
                    "description": "A JSON options file for fusedep paint (planner, nozzle, "
                                   "printer, ...); empty: fusedep's defaults or "
                                   "$FUSEDEP_PAINT_CONFIG.",
                    "type": "str",
                    "default_value": "",
                },
                "colour": {
                    "label": "Colour source",
                    "description": "tool: each extruder in its material's colour; or any "
                                   "fusedep --color source (gradient:z:#ff0000,#0000ff, "
                                   "image:FILE:cylinder, mesh:FILE.obj); empty: the options "
                                   "file's.",
                    "type": "str",
                    "default_value": "tool",
                },
            },
        })

    def execute(self, data):
        text = "".join(data)
        handle, path = tempfile.mkstemp(suffix=".gcode", prefix="fusedep-")
        try:
            with os.fdopen(handle, "w", newline="") as f:
                f.write(text)
            command = paint_command(self.getSettingValueByKey("program"),
                                    self.getSettingValueByKey("config"),
                                    self.getSettingValueByKey("colour"), cura_tool_colours(),
                                    path)
            done = subprocess.run(command, capture_output=True, text=True)
            if done.returncode != 0:
                raise RuntimeError("fusedep paint failed: " +
                                   (done.stderr.strip() or done.stdout.strip()))
            with open(path, newline="") as f:
                painted = f.read()
        finally:
            for leftover in (path, path + ".bak"):
                if os.path.exists(leftover):
                    os.remove(leftover)
        return split_layers(painted)
