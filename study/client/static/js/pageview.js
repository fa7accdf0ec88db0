// The 2-D page around the scene, drawn from the core's view: the status line, Enter VR (xr
// mode), the typed forms (both modes), and in desktop mode the keyboard's toolbar and the
// live region (access.js). DOM only: what shows is screens/page.js's and the screens' answer.
import { showDemographics, showFreeform, showFormProblem } from './forms.js';
import { Controls, announce, pressables } from './access.js';
import { pageFor } from './screens/page.js';

export class PageView {
  /**
   * doc: the document; submit(kind, answers): a form was sent; press(target): a toolbar
   * button was pressed; focus(target | null): a toolbar button has the focus (or none).
   */
  constructor(doc, { submit, press, focus }) {
    this.doc = doc;
    this.submit = submit;
    this.formShown = null; // the form message the form host holds
    this.controls = new Controls(doc.getElementById('controls'), { press, focus });
  }

  /** Bring the page to `view`; `shown`: the panels' specs (screens/index.js); `inXR`: in VR now. */
  draw(view, shown, inXR) {
    this.drawPage(view, inXR);
    this.drawAccess(view, shown);
  }

  drawPage(view, inXR) {
    const doc = this.doc;
    const page = pageFor(view, inXR);
    const formHost = doc.getElementById('form-host');
    const form = view.form;
    if (page.showForm && this.formShown !== form.message) {
      this.formShown = form.message;
      const kind = form.kind;
      (kind === 'demographics' ? showDemographics : showFreeform)(formHost, form.message, (answers) => this.submit(kind, answers));
    }
    if (!form) this.formShown = null;
    if (page.showForm) showFormProblem(formHost, page.problem);
    formHost.hidden = !page.showForm;
    const status = doc.getElementById('status');
    status.textContent = page.status;
    status.hidden = page.showForm || !page.status;
    doc.getElementById('enter-vr').hidden = !page.showEnter;
    doc.getElementById('page').hidden = !page.showPage;
    doc.body.dataset.phase = view.phase;
  }

  // Desktop: the live region says what the panel says; the toolbar lists what can be pressed.
  drawAccess(view, shown) {
    const desktop = view.mode === 'desktop';
    this.controls.container.hidden = !desktop;
    const spec = shown.bar ?? shown.big;
    announce(this.doc.getElementById('announce'), desktop && spec ? [spec.kicker, spec.title, spec.body].filter(Boolean).join('. ') : '');
    const t = view.trial;
    const ranking = t && view.phase === 'ranking' && !t.rankingSent ? t.ranking : null;
    this.controls.update(desktop ? pressables([shown.big, shown.bar], t ? t.message.scenario.obstacles : [], ranking) : []);
  }

  /** Say on the page that entering VR failed. */
  showXRFailure(error) {
    this.doc.getElementById('status').textContent = `Could not enter VR: ${error}`;
  }

  /** Whether the Enter VR button shows. */
  get offersEnterVR() {
    return !this.doc.getElementById('enter-vr').hidden;
  }
}
