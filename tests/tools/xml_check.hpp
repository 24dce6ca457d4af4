// A well-formedness check for the SVG that tele-sweep writes, so the tests need no XML library:
// one root element, properly nested and closed tags, quoted and unique attributes, and no '&'
// but the five predefined and numeric entities. It also counts the elements by name.
//
//   const auto x = tele::test::checkXml(svg);
//   CHECK(x.ok);
//   CHECK(x.root == "svg");
//   CHECK(x.count("polyline") == 4);
//
// Not a full parser: no DOCTYPE, CDATA or namespaces beyond names with ':'.
#pragma once

#include <cctype>
#include <map>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace tele::test {

struct XmlCheck {
  bool ok = false;
  std::string root;
  std::string error;                  // what went wrong and where (byte offset)
  std::map<std::string, int> counts;  // elements by name

  // How many <name> elements there are.
  [[nodiscard]] int count(const std::string& name) const {
    const auto it = counts.find(name);
    return it == counts.end() ? 0 : it->second;
  }
};

namespace xml_detail {

inline bool nameStart(char c) {
  return std::isalpha(static_cast<unsigned char>(c)) || c == '_' || c == ':';
}
inline bool nameChar(char c) {
  return nameStart(c) || std::isdigit(static_cast<unsigned char>(c)) || c == '-' || c == '.';
}

// True when every '&' in `s` starts a known entity and there is no '<'.
inline bool cleanText(std::string_view s) {
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '<') return false;
    if (s[i] != '&') continue;
    const size_t semi = s.find(';', i);
    if (semi == std::string_view::npos) return false;
    const std::string_view e = s.substr(i + 1, semi - i - 1);
    static const std::set<std::string_view> kNamed = {"amp", "lt", "gt", "quot", "apos"};
    bool numeric = e.size() > 1 && e[0] == '#';
    for (size_t k = 1; numeric && k < e.size(); ++k) {
      numeric = std::isxdigit(static_cast<unsigned char>(e[k])) || (k == 1 && e[k] == 'x');
    }
    if (!kNamed.count(e) && !numeric) return false;
    i = semi;
  }
  return true;
}

}  // namespace xml_detail

inline XmlCheck checkXml(std::string_view x) {
  using namespace xml_detail;
  XmlCheck r;
  std::vector<std::string> open;
  bool root_closed = false;
  size_t i = 0;
  auto fail = [&](const std::string& why) {
    r.ok = false;
    r.error = why + " at byte " + std::to_string(i);
    return r;
  };
  auto skipSpace = [&] {
    while (i < x.size() && std::isspace(static_cast<unsigned char>(x[i]))) ++i;
  };
  while (i < x.size()) {
    // Character data up to the next tag: clean inside the root, only blanks outside it.
    const size_t lt = x.find('<', i);
    const std::string_view chars = x.substr(i, lt == std::string_view::npos ? x.npos : lt - i);
    if (open.empty()) {
      for (const char c : chars) {
        if (!std::isspace(static_cast<unsigned char>(c))) return fail("text outside the root");
      }
    } else if (!cleanText(chars)) {
      return fail("bad character data");
    }
    if (lt == std::string_view::npos) break;
    i = lt;
    const std::string_view rest = x.substr(i);
    // Declarations and comments.
    if (rest.substr(0, 2) == "<?") {
      if (!r.root.empty()) return fail("processing instruction after the root started");
      const size_t end = x.find("?>", i);
      if (end == std::string_view::npos) return fail("unterminated <?");
      i = end + 2;
      continue;
    }
    if (rest.substr(0, 4) == "<!--") {
      const size_t end = x.find("-->", i);
      if (end == std::string_view::npos) return fail("unterminated comment");
      i = end + 3;
      continue;
    }
    // An end tag must close the innermost open element.
    if (rest.substr(0, 2) == "</") {
      i += 2;
      const size_t start = i;
      while (i < x.size() && nameChar(x[i])) ++i;
      const std::string name(x.substr(start, i - start));
      skipSpace();
      if (i >= x.size() || x[i] != '>') return fail("bad end tag");
      if (open.empty() || open.back() != name) return fail("mismatched </" + name + ">");
      open.pop_back();
      root_closed = open.empty();
      ++i;
      continue;
    }
    // A start tag: name, attributes, then '>' or "/>".
    ++i;
    if (i >= x.size() || !nameStart(x[i])) return fail("bad tag name");
    const size_t start = i;
    while (i < x.size() && nameChar(x[i])) ++i;
    const std::string name(x.substr(start, i - start));
    if (open.empty()) {
      if (root_closed) return fail("second root element <" + name + ">");
      r.root = name;
    }
    ++r.counts[name];
    std::set<std::string> attrs;
    bool self_closing = false;
    while (true) {
      const size_t before = i;
      skipSpace();
      if (i >= x.size()) return fail("unterminated <" + name);
      if (x.substr(i, 2) == "/>") {
        self_closing = true;
        i += 2;
        break;
      }
      if (x[i] == '>') {
        ++i;
        break;
      }
      if (i == before || !nameStart(x[i])) return fail("bad attribute in <" + name + ">");
      const size_t a0 = i;
      while (i < x.size() && nameChar(x[i])) ++i;
      const std::string attr(x.substr(a0, i - a0));
      if (!attrs.insert(attr).second) return fail("repeated attribute " + attr);
      skipSpace();
      if (i >= x.size() || x[i] != '=') return fail("attribute " + attr + " without '='");
      ++i;
      skipSpace();
      if (i >= x.size() || (x[i] != '"' && x[i] != '\'')) return fail("unquoted " + attr);
      const char q = x[i++];
      const size_t end = x.find(q, i);
      if (end == std::string_view::npos) return fail("unterminated value of " + attr);
      if (!cleanText(x.substr(i, end - i))) return fail("bad value of " + attr);
      i = end + 1;
    }
    if (self_closing)
      root_closed = root_closed || open.empty();
    else
      open.push_back(name);
  }
  if (!open.empty()) return fail("<" + open.back() + "> is not closed");
  if (r.root.empty()) return fail("no root element");
  r.ok = true;
  return r;
}

}  // namespace tele::test
