// The map of the console's pages: a world's objects as SVG shapes, each an element carrying its world id
// (data-object-id) that can be clicked or chosen with the keyboard. The live page (console.js), the teach
// page and the study page (people.js) all draw with it.
"use strict";
(function () {
  const SVG = "http://www.w3.org/2000/svg";

  function svg(tag, attrs, text) {
    const node = document.createElementNS(SVG, tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
    if (text !== undefined) node.textContent = text;
    return node;
  }

  // Map coordinates of a world (x east, y north, metres) to the SVG's (y down), and the size of one unit
  // of drawing (a hundredth of the larger side).
  function frame(world) {
    const [x0, y0, x1, y1] = world.bounds;
    const width = x1 - x0, height = y1 - y0;
    const X = (x) => x - x0;
    const Y = (y) => y1 - y;
    const pts = (points) => points.map(([x, y]) => `${X(x).toFixed(2)},${Y(y).toFixed(2)}`).join(" ");
    return { width, height, X, Y, pts, unit: Math.max(width, height) / 100, viewBox: `0 0 ${width} ${height}` };
  }

  function describe(o) {
    return `object ${o.id}: ${o.label === null ? "unknown" : o.words}`;
  }

  // One polygon per object, carrying data-object-id (and data-id, which the live page's overlays share).
  function objects(world, f) {
    const group = svg("g", { id: "objects" });
    for (const o of world.objects) {
      group.append(svg("polygon", { class: "object", points: f.pts(o.polygon), fill: o.colour,
        "fill-opacity": o.terrain ? 0.35 : 0.8, "stroke-width": f.unit * 0.08, "data-id": o.id,
        "data-object-id": o.id, role: "button", tabindex: "0", "aria-label": describe(o) }));
    }
    return group;
  }

  function centroid(points) {
    let x = 0, y = 0;
    for (const [px, py] of points) { x += px; y += py; }
    return [x / points.length, y / points.length];
  }

  // The objects' ids at their centres; they let clicks through to the object under them.
  function labels(world, f) {
    const group = svg("g", { id: "labels", "pointer-events": "none" });
    for (const o of world.objects) {
      const [cx, cy] = centroid(o.polygon);
      group.append(svg("text", { class: "object-id", x: f.X(cx), y: f.Y(cy), "font-size": f.unit * 2.2,
        "stroke-width": f.unit * 0.25 }, o.id));
    }
    return group;
  }

  // An arrow-head at a pose, pointing the way it faces.
  function heading(pose, X, Y, size) {
    const c = Math.cos(pose.yaw), s = Math.sin(pose.yaw);
    const corner = (fx, fy) => `${X(pose.x + size * (fx * c - fy * s)).toFixed(2)},${Y(pose.y + size * (fx * s + fy * c)).toFixed(2)}`;
    return [corner(1, 0), corner(-0.6, 0.55), corner(-0.3, 0), corner(-0.6, -0.55)].join(" ");
  }

  function robot(pose, f) {
    return svg("polygon", { id: "robot", points: heading(pose, f.X, f.Y, f.unit * 2.5), fill: "#ffffff", stroke: "#000",
      "stroke-width": f.unit * 0.15, "pointer-events": "none" });
  }

  // onObject(id, event) for a click on an object (or Enter or Space on a focused one); onNothing(event)
  // for a click on the map that hits no object.
  function onClick(map, onObject, onNothing) {
    const objectOf = (node) => (node && node.closest ? node.closest("[data-object-id], [data-id]") : null);
    map.addEventListener("click", (event) => {
      const target = objectOf(event.target);
      if (target) onObject(target.getAttribute("data-object-id") || target.getAttribute("data-id"), event);
      else if (onNothing) onNothing(event);
    });
    map.addEventListener("keydown", (event) => {
      if (event.key !== "Enter" && event.key !== " ") return;
      const target = objectOf(event.target);
      if (!target) return;
      event.preventDefault();
      onObject(target.getAttribute("data-object-id") || target.getAttribute("data-id"), event);
    });
  }

  window.TbsMap = { SVG, svg, frame, objects, labels, centroid, heading, robot, onClick, describe };
})();
