// tele-sweep's grid: axis parsing and its errors, merging the profile's axes with --grid, the
// cross product's order, and the overrides each point gives the profile loader.
#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "tele/config/profile.hpp"
#include "tele/core/error.hpp"
#include "tele/tools/sweep_grid.hpp"

using namespace tele::sweep;

namespace {

// The error message of parsing `text` as an axis, or "" when it parses.
std::string axisError(const std::string& text) {
  try {
    (void)parseAxis(text, "--grid");
  } catch (const tele::ConfigError& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

}  // namespace

TEST_CASE("an axis is a key and its values, in the order given, blanks trimmed") {
  const Axis a = parseAxis(" video.fps = 1, 2,2.5 ", "--grid");
  CHECK(a.key == "video.fps");
  CHECK(a.values == std::vector<std::string>{"1", "2", "2.5"});
  CHECK(parseAxis("threading.mode=multi", "--grid").values == std::vector<std::string>{"multi"});
  CHECK(parseAxis("resolution=1280x720,1920X1080", "--grid").values.size() == 2);
}

TEST_CASE("malformed axes are refused with a message naming the axis") {
  CHECK(contains(axisError("video.fps"), "--grid 'video.fps': expected key=v1,v2,..."));
  CHECK(contains(axisError("=1,2"), "has no key"));
  CHECK(contains(axisError("video.fps="), "axis 'video.fps' has no values"));
  CHECK(contains(axisError("video.fps=  "), "has no values"));
  CHECK(contains(axisError("video.fps=1,,2"), "has an empty value"));
  CHECK(contains(axisError("video.fps=1,2,"), "has an empty value"));
  CHECK(contains(axisError("video.fps=2,2"), "repeats the value '2'"));
  CHECK(contains(axisError("resolution=1280"), "resolution '1280' is not WIDTHxHEIGHT"));
  CHECK(contains(axisError("resolution=axb"), "is not WIDTHxHEIGHT"));
  CHECK(contains(axisError("resolution=0x720"), "is not WIDTHxHEIGHT"));
  CHECK(contains(axisError("resolution=99999999999x720"), "is not WIDTHxHEIGHT"));
  CHECK_THROWS_AS((void)parseAxes({"video.fps=1", "video.fps=2"}, "--grid"), tele::ConfigError);
}

TEST_CASE("a --grid axis replaces the profile's axis of the same key in place; new ones append") {
  const auto base = parseAxes({"threading.mode=single,multi", "video.fps=1,2"}, "sweep.grid");
  const auto merged = mergeAxes(base, parseAxes({"video.fps=5", "video.quality=50"}, "--grid"));
  REQUIRE(merged.size() == 3);
  CHECK(merged[0].key == "threading.mode");
  CHECK(merged[1].key == "video.fps");
  CHECK(merged[1].values == std::vector<std::string>{"5"});
  CHECK(merged[2].key == "video.quality");
  CHECK(mergeAxes({}, {}).empty());
  // Two axes setting video.width would fight over it.
  CHECK_THROWS_AS((void)mergeAxes(parseAxes({"resolution=640x480"}, "g"),
                                  parseAxes({"video.width=320"}, "--grid")),
                  tele::ConfigError);
}

TEST_CASE("the cross product runs the last axis fastest and numbers the points") {
  const auto points =
      expandGrid(parseAxes({"threading.mode=single,multi", "video.fps=1,2,5"}, "--grid"));
  REQUIRE(points.size() == 6);
  const std::vector<std::pair<std::string, std::string>> expect[] = {
      {{"threading.mode", "single"}, {"video.fps", "1"}},
      {{"threading.mode", "single"}, {"video.fps", "2"}},
      {{"threading.mode", "single"}, {"video.fps", "5"}},
      {{"threading.mode", "multi"}, {"video.fps", "1"}},
      {{"threading.mode", "multi"}, {"video.fps", "2"}},
      {{"threading.mode", "multi"}, {"video.fps", "5"}},
  };
  for (size_t i = 0; i < points.size(); ++i) {
    CHECK(points[i].index == i);
    CHECK(points[i].coords == expect[i]);
  }
  CHECK(points[4].describe() == "threading.mode=multi, video.fps=2");
  CHECK(points[4].name() == "p004-multi-2");
  REQUIRE(points[4].value("video.fps") != nullptr);
  CHECK(*points[4].value("video.fps") == "2");
  CHECK(points[4].value("video.quality") == nullptr);
}

TEST_CASE("no axes is one point: the profile as is") {
  const auto points = expandGrid({});
  REQUIRE(points.size() == 1);
  CHECK(points[0].coords.empty());
  CHECK(points[0].describe() == "(the profile as is)");
  CHECK(points[0].name() == "p000");
  CHECK(points[0].overrides({"link.jitter_ms=0"}) == std::vector<std::string>{"link.jitter_ms=0"});
}

TEST_CASE("point overrides follow the base ones; resolution sets width and height") {
  CHECK(axisOverrides("resolution", "1920x1080") ==
        std::vector<std::string>{"video.width=1920", "video.height=1080"});
  CHECK(axisOverrides("video.fps", "2.5") == std::vector<std::string>{"video.fps=2.5"});
  const auto points =
      expandGrid(parseAxes({"resolution=640x480,1920x1080", "threading.cpus=0-1"}, "--grid"));
  REQUIRE(points.size() == 2);
  CHECK(points[1].overrides({"video.fps=5"}) ==
        std::vector<std::string>{"video.fps=5", "video.width=1920", "video.height=1080",
                                 "threading.cpus=0-1"});
  // Names stay safe for a directory whatever the values hold.
  CHECK(points[1].name() == "p001-1920x1080-0_1");

  // The profile loader takes them as --set overrides, the axes winning over the base.
  const tele::Profile p = tele::loadProfile("default", points[1].overrides({"video.width=320"}));
  CHECK(p.video.width == 1920);
  CHECK(p.video.height == 1080);
  CHECK(p.threading.cpus == std::vector<int>{0, 1});
}

TEST_CASE("a grid beyond kMaxPoints is refused") {
  std::vector<std::string> values;
  for (int i = 0; i < 101; ++i) values.push_back(std::to_string(i));
  std::string list;
  for (const auto& v : values) list += (list.empty() ? "" : ",") + v;
  const auto axes = parseAxes({"a=" + list, "b=" + list}, "--grid");
  CHECK_THROWS_AS((void)expandGrid(axes), tele::ConfigError);
}
