// The campaigns card: GET /api/campaigns (list, progress, outcome counts) and, for the chosen
// one, its tolerance maps and outcome counts (the PNG figures the service drew) and its results.
// Uses `api`, `el` and `$` of app.js.
"use strict";

const campaigns = { selected: null, timer: null };

const outcomeText = (summary) =>
  summary ? Object.entries(summary.outcomes).map(([k, n]) => `${n} ${k}`).join(", ") : "";

function renderCampaigns(list) {
  const body = $("#campaigns tbody");
  body.replaceChildren(...list.map((c) => {
    const tr = el("tr", { className: c.id === campaigns.selected ? "selected" : "" },
      el("td", { textContent: c.name }), el("td", { textContent: c.status }),
      el("td", { textContent: `${c.progress.done}/${c.progress.total}` }),
      el("td", { textContent: c.error || outcomeText(c.summary) }));
    tr.dataset.id = c.id;
    tr.addEventListener("click", () => selectCampaign(c.id));
    return tr;
  }));
  const mine = list.find((c) => c.id === campaigns.selected);
  if (mine) renderCampaign(mine);
  const live = list.some((c) => c.status === "queued" || c.status === "running");
  clearTimeout(campaigns.timer);
  if (live) campaigns.timer = setTimeout(refreshCampaigns, 2000);
}

function renderCampaign(c) {
  $("#campaign-detail").hidden = false;
  const s = c.summary;
  $("#campaign-line").textContent = s
    ? `${c.name}: ${s.flights} flights, ${s.failed} failed, ${s.wall_s.toFixed(1)} s on ${s.engine.workers} worker(s) ` +
      `(${s.engine.cluster} Dask cluster); ${outcomeText(s)}`
    : `${c.name}: ${c.status}, ${c.progress.done} of ${c.progress.total} flights` + (c.error ? ` (${c.error})` : "");
  const link = $("#campaign-results");
  link.hidden = !c.results_url;
  if (c.results_url) link.href = c.results_url;
  const shown = [...$("#campaign-figures").children].map((img) => img.getAttribute("src"));
  if (shown.join() !== c.figures.join()) {
    $("#campaign-figures").replaceChildren(...c.figures.map((src) => el("img", { src, alt: src.split("/").pop() })));
  }
}

async function refreshCampaigns() {
  try {
    renderCampaigns(await api.get("/campaigns"));
  } catch (err) {
    $("#campaign-line").textContent = `campaigns: ${err.message}`;
  }
}

function selectCampaign(id) {
  campaigns.selected = id;
  refreshCampaigns();
}

$("#refresh-campaigns").addEventListener("click", refreshCampaigns);
refreshCampaigns();
