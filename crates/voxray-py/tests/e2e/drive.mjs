// Drives voxray.Widget in JupyterLab in headless Chromium (Debian's, through
// playwright-core: no browser download): runs the notebook's cell, waits for
// the first frame, drags across the picture, waits for the full frame after
// the move, and prints what it saw as JSON.
//   node drive.mjs URL SCREENSHOT.png
import { chromium } from "playwright-core";

const [url, shot] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
  ],
});
const result = {};
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 960 } });
  page.setDefaultTimeout(120000);
  await page.goto(url);
  const cell = page.locator(".jp-Notebook .jp-Cell").first();
  await cell.waitFor();
  // Run the cell once the kernel is there (idle); try again through the Run menu if nothing shows.
  await page.locator(".jp-StatusBar-Item", { hasText: "Idle" }).first().waitFor();
  const widget = page.locator(".voxray-widget[data-frame-id]");
  for (let attempt = 0; ; attempt++) {
    if (attempt === 0) {
      await cell.locator(".cm-content").click();
      await page.keyboard.press("Shift+Enter");
    } else {
      await page.locator(".lm-MenuBar-itemLabel", { hasText: /^Run$/ }).click();
      await page.locator(".lm-Menu-itemLabel", { hasText: /^Run All Cells$/ }).click();
    }
    try {
      await widget.waitFor({ timeout: 40000 });
      break;
    } catch (e) {
      if (attempt >= 2) throw e;
    }
  }
  // A digest of what the picture shows (the frame drawn into a canvas).
  const digest = () =>
    page.evaluate(async () => {
      const img = document.querySelector(".voxray-widget img");
      await img.decode();
      const c = document.createElement("canvas");
      c.width = img.naturalWidth;
      c.height = img.naturalHeight;
      const g = c.getContext("2d");
      g.drawImage(img, 0, 0);
      const d = g.getImageData(0, 0, c.width, c.height).data;
      let sum = 0, weighted = 0;
      for (let i = 0; i < d.length; i += 4) {
        sum += d[i] + d[i + 1] + d[i + 2];
        weighted += (d[i] + d[i + 1] + d[i + 2]) * ((i / 4) % c.width);
      }
      return { w: c.width, h: c.height, sum, centroid: weighted / Math.max(sum, 1) };
    });
  const frameId = async () => Number(await widget.getAttribute("data-frame-id"));
  result.before = await digest();
  result.frameBefore = await frameId();
  const view = page.locator(".voxray-widget .voxray-view");
  const box = await view.boundingBox();
  const [cx, cy] = [box.x + box.width / 2, box.y + box.height / 2];
  await page.mouse.move(cx - 60, cy);
  await page.mouse.down();
  for (let i = 1; i <= 12; i++) {
    await page.mouse.move(cx - 60 + i * 10, cy + i * 2);
    await page.waitForTimeout(30);
  }
  await page.mouse.up();
  // The full frame follows the move.
  await page.waitForFunction(
    (before) => {
      const w = document.querySelector(".voxray-widget");
      return Number(w.dataset.frameId) > before + 1 && w.dataset.quality === "full";
    },
    result.frameBefore,
  );
  result.after = await digest();
  result.frameAfter = await frameId();
  result.error = await page.locator(".voxray-widget .voxray-error").textContent();
  await page.screenshot({ path: shot });
} catch (e) {
  result.failure = String(e && e.stack ? e.stack : e);
  for (const p of browser.contexts().flatMap((c) => c.pages())) {
    await p.screenshot({ path: shot }).catch(() => {});
  }
} finally {
  await browser.close();
}
console.log(JSON.stringify(result));
