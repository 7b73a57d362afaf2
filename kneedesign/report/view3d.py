"""Interactive 3D view of the knee assembly (plotly Mesh3d, WebGL), the bracket coloured by its FEA stress.

Frame: the shank frame of a left leg (x forward, y outboard, z up at q = 0), shown in millimetres. The
parts come from the build's STL files (the wheel's own frame moved to the wheel centre of
`design.json` `layout_m`); with a load-check stress field (`stress_bracket.npz`) the bracket is drawn as
the FEA surface instead, coloured by the von Mises stress of its worst case, and a menu switches cases.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.parts import BRACKET_PART, FOOT_PART, SHIN_PART, TREAD_RING_PART, WHEEL_PART, part_specs
from .page import esc

#: part colours (SLS PA12 light grey, CFRP tube near black, the stock foot's rubber dark grey, PU tread black)
PART_COLORS = {BRACKET_PART: "#b8c0cc", WHEEL_PART: "#7d8ca3", SHIN_PART: "#30343b", FOOT_PART: "#4a4f57",
               TREAD_RING_PART: "#1f2226"}
#: legend names: the registry's labels (the shin is the tube)
PART_LABELS = {p.name: p.label or p.name for p in part_specs()} | {SHIN_PART: "shin tube"}
STRESS_COLORSCALE = "Viridis"  # as the load check's stress_<case>.png pictures
#: camera presets (plotly scene cameras; `center` shifts the view up to the knee, in scene units)
CAMERAS = {
    "knee, inboard": dict(eye=dict(x=1.2, y=-1.1, z=0.5), center=dict(x=0.0, y=0.0, z=0.28)),
    "knee, outboard": dict(eye=dict(x=1.0, y=1.25, z=0.5), center=dict(x=0.0, y=0.0, z=0.28)),
    "front": dict(eye=dict(x=2.0, y=0.0, z=0.1), center=dict(x=0.0, y=0.0, z=0.1)),
    "whole leg": dict(eye=dict(x=1.5, y=-1.3, z=0.6), center=dict(x=0.0, y=0.0, z=0.0)),
}
_LIGHT = dict(ambient=0.5, diffuse=0.75, specular=0.15, roughness=0.7, fresnel=0.05)


@dataclass(frozen=True)
class PartMesh:
    """A part to draw: name, (k, 3) vertices [m] in the shank frame, (t, 3) faces."""

    name: str
    vertices_m: np.ndarray
    faces: np.ndarray


def _mesh_trace(go, p: PartMesh, **kw):
    v = np.asarray(p.vertices_m, float) * 1000.0
    f = np.asarray(p.faces, np.int64)
    return go.Mesh3d(x=v[:, 0].astype(np.float32), y=v[:, 1].astype(np.float32), z=v[:, 2].astype(np.float32),
                     i=f[:, 0].astype(np.int32), j=f[:, 1].astype(np.int32), k=f[:, 2].astype(np.int32),
                     showlegend=True, flatshading=True, lighting=_LIGHT,
                     lightposition=dict(x=2000, y=3000, z=5000), **({"name": PART_LABELS.get(p.name, p.name)} | kw))


def _case_title(field: dict, i: int) -> str:
    fsf = float(field["fatigue_safety_factor"][i]) if "fatigue_safety_factor" in field else float("nan")
    return (f"von Mises, {esc(field['case_names'][i])}: peak {field['peak_von_mises_pa'][i] / 1e6:.1f} MPa, "
            f"SF {field['safety_factor'][i]:.2f}" + (f", fatigue SF {fsf:.2f}" if np.isfinite(fsf) else ""))


def _peak_annotation(field: dict, i: int) -> list[dict]:
    x, y, z = (np.asarray(field["peak_location_m"][i], float) * 1000.0).tolist()
    return [dict(x=x, y=y, z=z, text=f"peak {field['peak_von_mises_pa'][i] / 1e6:.1f} MPa", showarrow=True,
                 arrowhead=2, arrowwidth=1.5, arrowcolor="#b3261e", ax=60, ay=-50, font=dict(size=12, color="#b3261e"),
                 bgcolor="rgba(255,255,255,0.85)", bordercolor="#b3261e", borderwidth=1)]


def _hover_text(vm_mpa: np.ndarray, singular: np.ndarray) -> list[str]:
    return ["not evaluated (singular zone)" if s else f"{v:.1f} MPa" for v, s in zip(vm_mpa.tolist(), singular)]


def assembly_figure(parts: list[PartMesh], field: dict | None = None, title: str = ""):
    """The plotly figure: every part as a mesh; with `field` (see `loads.check.stress_field_npz`) the
    bracket is the FEA surface coloured by von Mises [MPa] (0 where only singular elements touch), with
    a case menu when the field holds more than one case."""
    import plotly.graph_objects as go

    traces = []
    annotations: list[dict] = []
    menus: list[dict] = []
    for p in parts:
        if p.name == BRACKET_PART and field is not None:
            continue
        traces.append(_mesh_trace(go, p, color=PART_COLORS.get(p.name, "#8c96a5"), opacity=1.0,
                                  hovertemplate=f"{PART_LABELS.get(p.name, p.name)}<br>x %{{x:.1f}} y %{{y:.1f}} "
                                                "z %{z:.1f} mm<extra></extra>"))
    if field is not None:
        vm = np.where(field["singular"][None, :], 0.0, field["von_mises_pa"]) / 1e6
        cmax = [max(float(field["peak_von_mises_pa"][i]) / 1e6, 1e-9) for i in range(len(vm))]
        hover = [_hover_text(vm[i], field["singular"]) for i in range(len(vm))]
        bracket = PartMesh(BRACKET_PART, field["vertices_m"], field["faces"])
        traces.append(_mesh_trace(
            go, bracket, intensity=np.round(vm[0], 3).astype(np.float32), intensitymode="vertex",
            colorscale=STRESS_COLORSCALE, cmin=0.0, cmax=cmax[0], showscale=True,
            colorbar=dict(title=dict(text="von Mises [MPa]", side="right"), thickness=14, len=0.75, x=1.0),
            name="bracket (FEA stress)", text=hover[0],
            hovertemplate="bracket (FEA)<br>von Mises %{text}<br>x %{x:.1f} y %{y:.1f} z %{z:.1f} mm<extra></extra>"))
        annotations = _peak_annotation(field, 0)
        if len(vm) > 1:
            b = len(traces) - 1
            buttons = [dict(label=esc(field["case_names"][i]), method="update",
                            args=[{"intensity": [np.round(vm[i], 3).tolist()], "cmax": [cmax[i]], "text": [hover[i]]},
                                  {"scene.annotations": _peak_annotation(field, i), "title.text": _case_title(field, i)},
                                  [b]])
                       for i in range(len(vm))]
            menus.append(dict(buttons=buttons, direction="down", x=0.0, xanchor="left", y=1.0, yanchor="top",
                              showactive=True, bgcolor="#fff", bordercolor="#c5ccd6", font=dict(size=12)))
    menus.append(dict(type="buttons", direction="left", x=1.0, xanchor="right", y=0.0, yanchor="bottom",
                      showactive=False, bgcolor="#fff", bordercolor="#c5ccd6", font=dict(size=11),
                      buttons=[dict(label=name, method="relayout", args=[{"scene.camera": cam}])
                               for name, cam in CAMERAS.items()]))
    axis = dict(showbackground=True, backgroundcolor="#f4f6f9", gridcolor="#dfe4ea", zerolinecolor="#c5ccd6",
                showspikes=False)
    fig = go.Figure(traces)
    fig.update_layout(
        title=dict(text=_case_title(field, 0) if field is not None else title, x=0.5, xanchor="center",
                   font=dict(size=13)),
        margin=dict(l=0, r=0, t=40, b=0), paper_bgcolor="#ffffff", showlegend=True,
        legend=dict(x=0.0, y=0.0, xanchor="left", yanchor="bottom", bgcolor="rgba(255,255,255,0.8)"),
        updatemenus=menus,
        scene=dict(aspectmode="data", annotations=annotations,
                   xaxis=dict(title=dict(text="x forward [mm]"), **axis),
                   yaxis=dict(title=dict(text="y outboard [mm]"), **axis),
                   zaxis=dict(title=dict(text="z up [mm]"), **axis),
                   camera=CAMERAS["knee, inboard"]))
    return fig
