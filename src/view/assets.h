#pragma once
// The viewer's page and script, compiled in (CMakeLists.txt makes view_assets.cpp from
// src/view/assets/ at configure time).
namespace dsmloop::view::assets {
extern const char* const kViewerHtml;
extern const char* const kViewerJs;
}  // namespace dsmloop::view::assets
