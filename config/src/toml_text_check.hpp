// A check of TOML text before toml++ parses it, for a bug of toml++ 3.3.0 (Debian 12's).
//
// toml++ 3.3.0 asks whether a non-ASCII code point is whitespace with a generated table that
// reaches an "unreachable" branch for U+00A1..U+0499, U+2C5E..U+2FFF, U+3001..U+3057 and
// U+FB26..U+FEFE: undefined behaviour (marzer/tomlplusplus issues 190 and 295, fixed upstream
// after 3.3.0). It may ask about any character outside a comment, inside strings too, so
// tomlTextProblem() refuses those code points everywhere but in comments, with a clear message,
// before toml++ sees the text. Found by the profile fuzz target (tests/fuzz/profile.cpp).
// Internal to config/.
//
//   if (auto why = tomlTextProblem(text)) throw ConfigError(path + ":" + *why);
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <string_view>

namespace tele::detail {

// True for the code points toml++ 3.3.0's is_non_ascii_horizontal_whitespace() has undefined
// behaviour on (its table, mirrored).
constexpr bool tomlWhitespaceUb(char32_t c) noexcept {
  if (c < 0xA0 || c > 0xFEFF || c == 0xA0 || c == 0x3000 || c == 0xFEFF) return false;
  const uint64_t block = (uint64_t{c} - 0xA0) / 0x3FA;
  if (((uint64_t{1} << block) & 0x7FFFFFFFFFFFF75Eull) != 0) return false;
  return block != 5 && block != 7;
}

// Decodes the UTF-8 code point at text[i]: its value and length, or U+FFFD and 1 for a byte
// that does not start a valid sequence (toml++ refuses invalid UTF-8 itself).
inline char32_t decodeUtf8(std::string_view text, size_t i, size_t& len) noexcept {
  const auto b = [&](size_t k) { return static_cast<unsigned char>(text[i + k]); };
  const unsigned char lead = b(0);
  len = 1;
  if (lead < 0x80) return lead;
  const size_t n = lead >= 0xF0 ? 4 : lead >= 0xE0 ? 3 : lead >= 0xC0 ? 2 : 0;
  if (n == 0 || lead > 0xF4 || i + n > text.size()) return 0xFFFD;
  char32_t c = lead & (0x7F >> n);
  for (size_t k = 1; k < n; ++k) {
    if ((b(k) & 0xC0) != 0x80) return 0xFFFD;
    c = (c << 6) | (b(k) & 0x3F);
  }
  const char32_t min = n == 2 ? 0x80 : n == 3 ? 0x800 : 0x10000;
  if (c < min || c > 0x10FFFF || (c >= 0xD800 && c <= 0xDFFF)) return 0xFFFD;
  len = n;
  return c;
}

// True when `text` is valid UTF-8 (as every TOML document must be).
inline bool validUtf8(std::string_view text) noexcept {
  for (size_t i = 0, len = 1; i < text.size(); i += len) {
    if (decodeUtf8(text, i, len) == 0xFFFD && len == 1) return false;
  }
  return true;
}

// Where in `text` toml++ 3.3.0 could meet its undefined behaviour, as "line:column: reason", or
// nullopt. Such code points are allowed only in comments (a '#' outside strings to the end of
// the line): toml++ skips a comment without asking about its characters, but it may ask about any
// other character, a string's included (a value such as +"..." is scanned as a number). With
// `anywhere`, comments are not exempt (for text that is not a document, such as a --set value).
inline std::optional<std::string> tomlTextProblem(std::string_view text, bool anywhere = false) {
  enum class In { kBare, kComment, kBasic, kLiteral, kMultiBasic, kMultiLiteral };
  In in = In::kBare;
  size_t line = 1;
  size_t column = 1;
  size_t i = 0;
  // The length of the run of `q` at i.
  const auto run = [&](char q) {
    size_t n = 0;
    while (i + n < text.size() && text[i + n] == q) ++n;
    return n;
  };
  while (i < text.size()) {
    size_t len = 1;
    const char32_t c = decodeUtf8(text, i, len);
    if (tomlWhitespaceUb(c) && (anywhere || in != In::kComment)) {
      char buf[128];
      std::snprintf(buf, sizeof buf,
                    "%zu:%zu: character U+%04X is not accepted%s (toml++ 3.3.0 mishandles it)",
                    line, column, static_cast<unsigned>(c), anywhere ? "" : " outside a comment");
      return std::string(buf);
    }
    // Follow the strings, as toml++ does, to know where comments start. A run of quotes opens
    // or closes a string as a whole (up to two quotes end a multi-line string's content).
    size_t step = len;
    switch (in) {
      case In::kBare:
        if (c == '#') {
          in = In::kComment;
        } else if (c == '"' || c == '\'') {
          const size_t n = run(static_cast<char>(c));
          if (n >= 3) {
            in = c == '"' ? In::kMultiBasic : In::kMultiLiteral;
            step = 3;
          } else if (n == 2) {
            step = 2;  // an empty string
          } else {
            in = c == '"' ? In::kBasic : In::kLiteral;
          }
        }
        break;
      case In::kComment:
        if (c == '\n') in = In::kBare;
        break;
      case In::kBasic:
      case In::kLiteral:
        if (c == '\n' || c == (in == In::kBasic ? '"' : '\'')) {
          in = In::kBare;
        } else if (in == In::kBasic && c == '\\' && i + 1 < text.size() &&
                   (text[i + 1] == '"' || text[i + 1] == '\\')) {
          step += 1;  // an escaped quote or backslash does not end the string
        }
        break;
      case In::kMultiBasic:
      case In::kMultiLiteral: {
        const char q = in == In::kMultiBasic ? '"' : '\'';
        if (in == In::kMultiBasic && c == '\\' && i + 1 < text.size() &&
            (text[i + 1] == '"' || text[i + 1] == '\\')) {
          step += 1;
        } else if (c == static_cast<char32_t>(q)) {
          const size_t n = run(q);
          step = n >= 3 ? std::min<size_t>(n, 5) : n;
          if (n >= 3) in = In::kBare;
        }
        break;
      }
    }
    // Advance, counting lines and columns (in code points) for the message.
    for (size_t k = 0; k < step && i < text.size(); ++k) {
      if (text[i] == '\n') {
        ++line;
        column = 1;
      } else if ((static_cast<unsigned char>(text[i]) & 0xC0) != 0x80) {
        ++column;
      }
      ++i;
    }
  }
  return std::nullopt;
}

// A TOML basic string: quotes, backslashes, control characters and the code points toml++ 3.3.0
// mishandles (toml_text_check.hpp) escaped, so that a dump reads back and a message quoting a
// value stays on one line.
inline std::string tomlQuote(const std::string& s) {
  std::string out = "\"";
  for (size_t i = 0, len = 1; i < s.size(); i += len) {
    const char32_t c = decodeUtf8(s, i, len);
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (c < 0x20 || c == 0x7f || tomlWhitespaceUb(c)) {
          char esc[8];
          std::snprintf(esc, sizeof esc, "\\u%04x", static_cast<unsigned>(c));
          out += esc;
        } else {
          out.append(s, i, len);
        }
    }
  }
  return out + "\"";
}

}  // namespace tele::detail
