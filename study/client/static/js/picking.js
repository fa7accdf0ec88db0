// What can be pointed at now and what is pointed at: the shown panels' buttons and, while
// ranking, the scene's objects; the pointed button drawn hovered, the pointed object boxed.
// The same for a controller's ray, the desktop's mouse and the keyboard's focus. three.js only.

export class Picking {
  /** stage: stage.js; trialView: trialview.js; view(): the core's view now. */
  constructor(stage, trialView, view) {
    this.stage = stage;
    this.trialView = trialView;
    this.view = view;
  }

  /** The meshes a ray can press now (each with userData {kind, id}). */
  pickables() {
    const list = [];
    for (const panel of [this.stage.big, this.stage.bar]) if (panel.group.visible) for (const mesh of panel.hitMeshes.values()) list.push(mesh);
    if (this.view()?.phase === 'ranking') list.push(...this.trialView.pickables());
    return list;
  }

  /** What `raycaster`'s ray points at first: {kind, id} or null. */
  pick(raycaster) {
    const hits = raycaster.intersectObjects(this.pickables(), false);
    return hits.length ? hits[0].object.userData : null;
  }

  /** Outline what is pointed at: a panel button drawn hovered, an object in the ranking boxed. */
  show(target) {
    const button = target?.kind === 'button' ? target.id : null;
    for (const panel of [this.stage.big, this.stage.bar]) panel.setHover(panel.hitMeshes.has(button) ? button : null);
    this.trialView.scene?.setHighlight(target?.kind === 'object' && this.view()?.phase === 'ranking' ? target.id : null);
  }
}
