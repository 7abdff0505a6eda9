#include "calib/swatches_csv.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <charconv>
#include <cmath>
#include <set>

#include "util/error.h"
#include "util/files.h"
#include "util/text.h"

namespace fusedep {

namespace {

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

bool IsBlank(const CsvRecord& r) { return r.fields.size() == 1 && Trim(r.fields[0]).empty(); }

// The location of a field in messages: "FILE: row R (line N), column 'C'".
struct Where {
  const std::string& origin;
  int row, line;
  std::string At(const std::string& column) const {
    return fmt::format("{}: row {} (line {}), column '{}'", origin, row, line, Printable(column));
  }
};

double ReadNumber(std::string_view raw, const Where& where, const std::string& column) {
  const std::string_view s = Trim(raw);
  if (s.empty())
    throw Error(fmt::format("{}: empty{}", where.At(column),
                            column == "L" || column == "a" || column == "b"
                                ? " (measure the swatch and fill in L,a,b)"
                                : ""));
  double v = 0;
  const char* first = s.data() + (s.front() == '+' ? 1 : 0);
  const auto [end, ec] = std::from_chars(first, s.data() + s.size(), v);
  if (ec == std::errc::result_out_of_range)
    throw Error(fmt::format("{}: '{}' is out of range", where.At(column), Printable(s)));
  if (ec != std::errc() || end != s.data() + s.size())
    throw Error(fmt::format("{}: '{}' is not a number", where.At(column), Printable(s)));
  if (!std::isfinite(v))
    throw Error(fmt::format("{}: '{}' is not finite", where.At(column), Printable(s)));
  return v;
}

// Checks the header and maps its material columns to the materials file.
void ReadHeader(SwatchSet& set, const CsvRecord& header, const Materials& materials) {
  const std::string& origin = set.source;
  for (const std::string& f : header.fields) set.header.emplace_back(Trim(f));
  const std::vector<std::string>& h = set.header;
  if (h.size() < 4 || h[0] != "L" || h[1] != "a" || h[2] != "b")
    throw Error(fmt::format(
        "{}: line {}: the header must be L,a,b followed by one column per material (has '{}')",
        origin, header.line, Printable(fmt::format("{}", fmt::join(h, ",")), 80)));
  std::set<std::string> seen;
  for (std::size_t c = 3; c < h.size(); ++c) {
    const int m = materials.IndexOf(h[c]);
    if (m < 0)
      throw Error(
          fmt::format("{}: line {}, column {} '{}': unknown material (the materials file "
                      "{} has {})",
                      origin, header.line, c + 1, Printable(h[c]), materials.source,
                      fmt::join(materials.Names(), ", ")));
    if (!seen.insert(h[c]).second)
      throw Error(fmt::format("{}: line {}, column {}: material '{}' named twice", origin,
                              header.line, c + 1, Printable(h[c])));
    set.columns.push_back(h[c]);
    set.column_material.push_back(m);
  }
}

Swatch ReadSwatch(const SwatchSet& set, const CsvRecord& rec, int row, int materials) {
  const Where where{set.source, row, rec.line};
  const std::vector<std::string>& h = set.header;
  if (rec.fields.size() != h.size()) {
    const std::string missing =
        rec.fields.size() < h.size()
            ? fmt::format(" (column '{}' onwards missing)", Printable(h[rec.fields.size()]))
            : "";
    throw Error(fmt::format("{}: row {} (line {}): has {} fields, the header {}{}", set.source, row,
                            rec.line, rec.fields.size(), h.size(), missing));
  }
  Swatch s;
  s.row = row;
  s.line = rec.line;
  for (int c = 0; c < 3; ++c) s.lab[c] = ReadNumber(rec.fields[c], where, h[c]);
  if (s.lab[0] < 0 || s.lab[0] > 100)
    throw Error(fmt::format("{}: L* = {} is outside [0, 100]", where.At("L"), s.lab[0]));
  for (int c = 1; c < 3; ++c)
    if (std::abs(s.lab[c]) > kMaxLabAb)
      throw Error(fmt::format("{}: {}* = {} is outside [-{}, {}]", where.At(h[c]), Printable(h[c]),
                              s.lab[c], kMaxLabAb, kMaxLabAb));
  s.fractions.assign(materials, 0.0);
  double sum = 0;
  for (std::size_t c = 3; c < h.size(); ++c) {
    const double f = ReadNumber(rec.fields[c], where, h[c]);
    if (f < 0) throw Error(fmt::format("{}: fraction {} is negative", where.At(h[c]), f));
    s.fractions[set.column_material[c - 3]] = f;
    sum += f;
  }
  if (std::abs(sum - 1.0) > kFractionSumTolerance)
    throw Error(fmt::format("{}: row {} (line {}): the fractions sum to {:.6g}, not 1 (within {})",
                            set.source, row, rec.line, sum, kFractionSumTolerance));
  for (double& f : s.fractions) f /= sum;
  return s;
}

}  // namespace

std::vector<CsvRecord> ParseCsvRecords(std::string_view text, const std::string& origin) {
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);  // UTF-8 byte-order mark
  std::vector<CsvRecord> out;
  CsvRecord rec;
  std::string field;
  int line = 1;
  rec.line = 1;
  bool quoted = false, after_quote = false;
  auto end_record = [&] {
    rec.fields.push_back(std::move(field));
    field.clear();
    out.push_back(std::move(rec));
    rec = CsvRecord{};
    after_quote = false;
  };
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') {
        field += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
        after_quote = true;
      } else {
        if (c == '\n') ++line;
        field += c;
      }
      continue;
    }
    if (c == ',') {
      rec.fields.push_back(std::move(field));
      field.clear();
      after_quote = false;
    } else if (c == '\n' || (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n')) {
      if (c == '\r') ++i;
      end_record();
      rec.line = ++line;
    } else if (c == '\r') {
      throw Error(fmt::format(
          "{}: line {}: a carriage return without a line feed: lines must end in LF or CRLF "
          "(save the file as CSV with Unix or Windows line ends)",
          origin, line));
    } else if (after_quote && c != ' ' && c != '\t') {
      throw Error(fmt::format("{}: line {}: text after a closing quote", origin, line));
    } else if (c == '"' && Trim(field).empty()) {
      field.clear();
      quoted = true;
    } else if (!after_quote) {
      field += c;
    }
  }
  if (quoted) throw Error(fmt::format("{}: line {}: a quote is never closed", origin, rec.line));
  if (!field.empty() || !rec.fields.empty() || after_quote) end_record();
  return out;
}

std::string CsvField(std::string_view field) {
  if (field.find_first_of(",\"\r\n") == std::string_view::npos) return std::string(field);
  std::string out = "\"";
  for (char c : field) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + '"';
}

SwatchSet ParseSwatchCsv(std::string_view text, const std::string& origin,
                         const Materials& materials) {
  SwatchSet set;
  set.source = origin;
  set.hash = Fnv1a64(text);
  std::vector<CsvRecord> records = ParseCsvRecords(text, origin);
  std::erase_if(records, IsBlank);
  if (records.empty()) throw Error(fmt::format("{}: empty (no header L,a,b,...)", origin));
  if (records.size() - 1 > kMaxSwatches)
    throw Error(fmt::format("{}: {} rows, at most {} are accepted", origin, records.size() - 1,
                            kMaxSwatches));
  ReadHeader(set, records[0], materials);
  for (std::size_t r = 1; r < records.size(); ++r) {
    set.swatches.push_back(ReadSwatch(set, records[r], static_cast<int>(r), materials.size()));
    set.records.push_back(std::move(records[r]));
  }
  if (set.swatches.empty()) throw Error(fmt::format("{}: has a header but no swatches", origin));
  return set;
}

SwatchSet LoadSwatchCsv(const std::filesystem::path& path, const Materials& materials) {
  return ParseSwatchCsv(ReadFile(path, kMaxJsonFileBytes), path.string(), materials);
}

std::string SwatchCsvTemplate(const std::vector<std::string>& names,
                              const std::vector<std::vector<double>>& mixtures) {
  std::string out = "L,a,b";
  for (const std::string& n : names) out += "," + CsvField(n);
  out += '\n';
  for (const std::vector<double>& m : mixtures) {
    out += ",,";
    for (double f : m) out += fmt::format(",{:.6g}", f);
    out += '\n';
  }
  return out;
}

}  // namespace fusedep
