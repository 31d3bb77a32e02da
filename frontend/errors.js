// Error banners next to where the user acted: an .error-slot in the same
// [data-error-scope] as the button, or one made right after it; the page's top slot
// (#global-error) when there is no anchor.

import { describeError } from "./api.js";
import { el, replace } from "./ui.js";

function slotFor(anchor) {
  if (!anchor) return document.getElementById("global-error");
  if (anchor.classList?.contains("error-slot")) return anchor;
  const scope = anchor.closest?.("[data-error-scope]");
  const slot = scope?.querySelector(".error-slot");
  if (slot) return slot;
  const made = el("div", { class: "error-slot" });
  anchor.after(made);
  return made;
}

/**
 * Show `err` in words next to `anchor` (an .error-slot, or an element inside a
 * [data-error-scope] that has one); `what` names the action ("upload", "simulate").
 */
export function showError(anchor, err, what = "") {
  const slot = slotFor(anchor);
  const text = describeError(err);
  replace(slot, el("div", { class: "error-banner", role: "alert", "data-testid": "error-banner" },
    el("span", { class: "error-text" }, what ? el("strong", {}, `${what}: `) : null, text),
    el("button", { class: "close", type: "button", title: "dismiss",
      "aria-label": "dismiss", onclick: () => slot.replaceChildren() }, "×")));
  slot.hidden = false;
  return slot;
}

export function clearError(anchor) {
  const slot = anchor ? slotFor(anchor) : document.getElementById("global-error");
  slot?.replaceChildren();
}
