// Opened from file:// (site/index.html), the theme's search cannot run: it needs a web worker, which
// browsers refuse to file:// pages, and the theme hides its search box there.  In its place the
// header says why and what to do; served (make docs-serve, or any web server on site/) search
// works as usual and this does nothing.
document.addEventListener("DOMContentLoaded", function () {
  if (window.location.protocol !== "file:") return;
  var header = document.querySelector(".md-header__inner");
  if (!header || header.querySelector(".auvsync-search-note")) return;
  var note = document.createElement("div");
  note.className = "auvsync-search-note";
  note.textContent = "Search needs a server: make docs-serve";
  note.title = "Opened from a file, the site has no search: run make docs-serve (mkdocs serve) and open http://127.0.0.1:8000/";
  var search = header.querySelector(".md-search");
  header.insertBefore(note, search || null);
});
