// The page of ip3d plot-log --html: one uPlot per signal of RUN, their time axes zoomed together.
"use strict";
(function () {
  const box = document.getElementById("plots");
  const width = Math.max(500, box.clientWidth - 10);
  const charts = [];
  let zooming = false;
  function zoomAll(source) {  // a drag on one plot zooms the time of every plot
    if (zooming) return;
    zooming = true;
    const {min, max} = source.scales.x;
    for (const chart of charts) if (chart !== source) chart.setScale("x", {min: min, max: max});
    zooming = false;
  }
  for (const signal of RUN.signals) {
    const element = document.createElement("div");
    box.appendChild(element);
    const options = {
      title: signal.name + (signal.unit ? " [" + signal.unit + "]" : ""), width: width, height: 160,
      scales: {x: {time: false}}, cursor: {sync: {key: "run"}},
      series: [{label: "time [s]"}, {label: signal.name, stroke: "#1f77b4", width: 1, spanGaps: false}],
      axes: [{label: "time [s]"}, {label: signal.unit}],
      hooks: {setScale: [(chart, key) => { if (key === "x") zoomAll(chart); }]},
    };
    charts.push(new uPlot(options, [RUN.time, signal.values], element));
  }
  window.ip3dReport = {charts: charts};
})();
