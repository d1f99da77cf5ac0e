// ViSP camera XML. Two layouts carry a <camera>:
//  - vpXmlParserCamera files: <root><camera><name/><image_width/><image_height/>
//      <model><type>perspectiveProjWithoutDistortion</type><px/><py/><u0/><v0/></model>
//      <model><type>perspectiveProjWithDistortion</type><px/><py/><u0/><v0/><kud/><kdu/></model>
//    </camera>...</root>, possibly with several cameras (names, image sizes);
//  - the model-based tracker's <conf> files: <camera><u0/><v0/><px/><py/></camera>.
// ViSP's distortion: kud maps undistorted to distorted coordinates, x_d = x (1 + kud r^2) on
// normalised coordinates, which is OpenCV's k1; kdu is the inverse map and is not needed.
// No XML library is linked for this: a small strict parser reads elements, text, comments,
// processing instructions, CDATA and the predefined entities, and rejects anything malformed.
#include <algorithm>
#include <cstdint>
#include <sstream>

#include "hal/camera/datasets/readers.h"
#include "hal/camera/datasets/text_parsing.h"

namespace diminish::hal {

namespace fs = std::filesystem;

namespace {

constexpr const char* kWithoutDistortion = "perspectiveProjWithoutDistortion";
constexpr const char* kWithDistortion = "perspectiveProjWithDistortion";

struct XmlElement {
  std::string name;
  std::string text;  // character data directly inside the element
  std::vector<XmlElement> children;
  int line = 0;

  const XmlElement* child(std::string_view child_name) const {
    for (const auto& c : children)
      if (c.name == child_name) return &c;
    return nullptr;
  }
};

class XmlParser {
 public:
  explicit XmlParser(std::string_view input) : s_(input) {}

  Result<XmlElement> parseDocument() {
    XmlElement root;
    if (startsWith("\xEF\xBB\xBF")) pos_ += 3;  // UTF-8 byte order mark
    if (!skipMisc()) return Failure{error_};
    if (!startsWith("<")) return Failure{message("expected the root element")};
    if (!parseElement(root, 0)) return Failure{error_};
    if (!skipMisc()) return Failure{error_};
    if (pos_ < s_.size()) return Failure{message("content after the root element")};
    return root;
  }

 private:
  static constexpr int kMaxDepth = 64;

  bool startsWith(std::string_view prefix) const { return s_.substr(pos_, prefix.size()) == prefix; }
  void advance(size_t n) {
    for (size_t i = 0; i < n && pos_ < s_.size(); ++i, ++pos_)
      if (s_[pos_] == '\n') ++line_;
  }
  std::string message(const std::string& what) const { return "line " + std::to_string(line_) + ": " + what; }
  bool fail(const std::string& what) {
    if (error_.empty()) error_ = message(what);
    return false;
  }
  bool skipPast(std::string_view terminator, const char* what) {
    const size_t end = s_.find(terminator, pos_);
    if (end == std::string_view::npos) return fail(std::string("unterminated ") + what);
    advance(end + terminator.size() - pos_);
    return true;
  }
  void skipSpace() {
    while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) advance(1);
  }
  // Whitespace, comments, processing instructions and a DOCTYPE outside the root element.
  bool skipMisc() {
    for (;;) {
      skipSpace();
      if (startsWith("<?")) {
        if (!skipPast("?>", "processing instruction")) return false;
      } else if (startsWith("<!--")) {
        if (!skipPast("-->", "comment")) return false;
      } else if (startsWith("<!DOCTYPE")) {
        const size_t end = s_.find('>', pos_);
        if (end != std::string_view::npos && s_.substr(pos_, end - pos_).find('[') != std::string_view::npos)
          return fail("a DOCTYPE with an internal subset is not supported");
        if (!skipPast(">", "DOCTYPE")) return false;
      } else {
        return true;
      }
    }
  }
  static bool isNameChar(char c, bool first) {
    const bool letter = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || c == ':' ||
                        static_cast<unsigned char>(c) >= 0x80;
    return first ? letter : letter || (c >= '0' && c <= '9') || c == '-' || c == '.';
  }
  bool parseName(std::string& out) {
    const size_t begin = pos_;
    if (pos_ >= s_.size() || !isNameChar(s_[pos_], true)) return fail("expected an element or attribute name");
    while (pos_ < s_.size() && isNameChar(s_[pos_], false)) ++pos_;
    out.assign(s_.substr(begin, pos_ - begin));
    return true;
  }
  bool decodeEntity(std::string& out) {
    const size_t end = s_.find(';', pos_);
    if (end == std::string_view::npos || end - pos_ > 12) return fail("a bare '&' (write &amp;)");
    const std::string_view entity = s_.substr(pos_ + 1, end - pos_ - 1);
    static const std::pair<std::string_view, char> kNamed[] = {
        {"lt", '<'}, {"gt", '>'}, {"amp", '&'}, {"quot", '"'}, {"apos", '\''}};
    for (const auto& [name, c] : kNamed)
      if (entity == name) {
        out += c;
        advance(end + 1 - pos_);
        return true;
      }
    if (entity.size() >= 2 && entity[0] == '#') {
      const bool hex = entity[1] == 'x';
      uint32_t code = 0;
      std::istringstream digits(std::string(entity.substr(hex ? 2 : 1)));
      digits >> (hex ? std::hex : std::dec) >> code;
      if (!digits.fail() && digits.eof() && code > 0 && code < 0x80) {
        out += static_cast<char>(code);
        advance(end + 1 - pos_);
        return true;
      }
    }
    return fail("unsupported entity &" + std::string(entity) + ";");
  }
  bool parseElement(XmlElement& element, int depth) {
    if (depth > kMaxDepth) return fail("elements nest too deeply");
    element.line = line_;
    advance(1);  // '<'
    if (!parseName(element.name)) return false;
    for (;;) {  // attributes: checked for form, then ignored (ViSP uses none)
      skipSpace();
      if (startsWith("/>")) {
        advance(2);
        return true;
      }
      if (startsWith(">")) {
        advance(1);
        break;
      }
      std::string attribute;
      if (!parseName(attribute)) return false;
      skipSpace();
      if (!startsWith("=")) return fail("attribute " + attribute + " has no value");
      advance(1);
      skipSpace();
      if (pos_ >= s_.size() || (s_[pos_] != '"' && s_[pos_] != '\'')) return fail("attribute value is not quoted");
      const char quote = s_[pos_];
      advance(1);
      if (!skipPast(std::string_view(&quote, 1), "attribute value")) return false;
    }
    for (;;) {
      if (pos_ >= s_.size())
        return fail("<" + element.name + "> opened on line " + std::to_string(element.line) + " is not closed");
      if (startsWith("</")) {
        advance(2);
        std::string closing;
        if (!parseName(closing)) return false;
        if (closing != element.name)
          return fail("</" + closing + "> closes <" + element.name + "> opened on line " +
                      std::to_string(element.line));
        skipSpace();
        if (!startsWith(">")) return fail("expected '>' after </" + closing);
        advance(1);
        return true;
      }
      if (startsWith("<!--")) {
        if (!skipPast("-->", "comment")) return false;
      } else if (startsWith("<![CDATA[")) {
        advance(9);
        const size_t end = s_.find("]]>", pos_);
        if (end == std::string_view::npos) return fail("unterminated CDATA section");
        element.text += s_.substr(pos_, end - pos_);
        advance(end + 3 - pos_);
      } else if (startsWith("<?")) {
        if (!skipPast("?>", "processing instruction")) return false;
      } else if (startsWith("<")) {
        element.children.emplace_back();
        if (!parseElement(element.children.back(), depth + 1)) return false;
      } else if (startsWith("&")) {
        if (!decodeEntity(element.text)) return false;
      } else {
        element.text += s_[pos_];
        advance(1);
      }
    }
  }

  std::string_view s_;
  size_t pos_ = 0;
  int line_ = 1;
  std::string error_;
};

struct VispModel {
  std::string type;
  double px = 0, py = 0, u0 = 0, v0 = 0, kud = 0;
};

struct VispCamera {
  std::string name;
  int width = 0, height = 0;  // 0: not in the file
  std::vector<VispModel> models;
  int line = 0;

  std::string describe() const {
    std::string s = "\"" + name + "\"";
    if (width > 0) s += " " + std::to_string(width) + "x" + std::to_string(height);
    for (const auto& m : models) s += " " + m.type;
    return s;
  }
};

void collectCameras(const XmlElement& e, std::vector<const XmlElement*>& out) {
  if (e.name == "camera") out.push_back(&e);
  for (const auto& c : e.children) collectCameras(c, out);
}

// Reads the named numeric children of `e`; every name must be present and hold a number.
std::string readNumbers(const XmlElement& e, const std::vector<std::pair<const char*, double*>>& fields) {
  for (const auto& [name, value] : fields) {
    const XmlElement* c = e.child(name);
    if (!c) return "line " + std::to_string(e.line) + ": <" + e.name + "> has no <" + name + ">";
    const auto number = text::parseDouble(text::trim(c->text));
    if (!number)
      return "line " + std::to_string(c->line) + ": <" + name + "> holds " + text::quoted(text::trim(c->text)) +
             ", not a finite number";
    *value = *number;
  }
  return {};
}

Result<VispCamera> readCamera(const XmlElement& e) {
  VispCamera camera;
  camera.line = e.line;
  if (const XmlElement* name = e.child("name")) camera.name = std::string(text::trim(name->text));
  for (const auto& [tag, value] :
       {std::pair{"image_width", &camera.width}, std::pair{"image_height", &camera.height}}) {
    const XmlElement* c = e.child(tag);
    if (!c) continue;
    const auto n = text::parseInt(text::trim(c->text));
    if (!n || *n <= 0 || *n > 1000000)
      return Failure{"line " + std::to_string(c->line) + ": <" + tag + "> is not a positive whole number"};
    *value = static_cast<int>(*n);
  }
  if ((camera.width > 0) != (camera.height > 0))
    return Failure{"line " + std::to_string(e.line) + ": <camera> gives only one of image_width, image_height"};

  auto check = [](const VispModel& m, int line) -> std::string {
    if (m.px <= 0 || m.py <= 0) return "line " + std::to_string(line) + ": px and py must be positive";
    return {};
  };
  for (const auto& c : e.children) {
    if (c.name != "model") continue;
    VispModel m;
    const XmlElement* type = c.child("type");
    if (!type) return Failure{"line " + std::to_string(c.line) + ": <model> has no <type>"};
    m.type = std::string(text::trim(type->text));
    std::vector<std::pair<const char*, double*>> fields = {{"px", &m.px}, {"py", &m.py}, {"u0", &m.u0}, {"v0", &m.v0}};
    double kdu = 0;
    if (m.type == kWithDistortion) {
      fields.push_back({"kud", &m.kud});
      fields.push_back({"kdu", &kdu});
    } else if (m.type != kWithoutDistortion) {
      return Failure{"line " + std::to_string(type->line) + ": model type " + text::quoted(m.type) + " is neither " +
                     kWithoutDistortion + " nor " + kWithDistortion};
    }
    if (std::string why = readNumbers(c, fields); !why.empty()) return Failure{why};
    if (std::string why = check(m, c.line); !why.empty()) return Failure{why};
    camera.models.push_back(m);
  }
  // The tracker's <conf> layout: the parameters sit directly in <camera>, without distortion.
  if (camera.models.empty() && (e.child("px") || e.child("u0"))) {
    VispModel m;
    m.type = kWithoutDistortion;
    if (std::string why = readNumbers(e, {{"px", &m.px}, {"py", &m.py}, {"u0", &m.u0}, {"v0", &m.v0}}); !why.empty())
      return Failure{why};
    if (std::string why = check(m, e.line); !why.empty()) return Failure{why};
    camera.models.push_back(m);
  }
  if (camera.models.empty())
    return Failure{"line " + std::to_string(e.line) + ": <camera> holds no <model> and no px, py, u0, v0"};
  return camera;
}

}  // namespace

Result<CameraIntrinsics> readVispCameraXml(const fs::path& xml, const VispCameraSelection& selection,
                                           cv::Size image_size) {
  auto contents = text::readFile(xml);
  if (!contents) return Failure{contents.error()};
  auto root = XmlParser(*contents).parseDocument();
  if (!root) return Failure{xml.string() + ": " + root.error()};
  std::vector<const XmlElement*> elements;
  collectCameras(*root, elements);
  if (elements.empty()) return Failure{xml.string() + ": holds no <camera>"};

  const std::string wanted = selection.with_distortion ? kWithDistortion : kWithoutDistortion;
  std::vector<VispCamera> all;
  std::vector<std::pair<const VispCamera*, const VispModel*>> matches;
  for (const XmlElement* e : elements) {
    auto camera = readCamera(*e);
    if (!camera) return Failure{xml.string() + ": " + camera.error()};
    all.push_back(std::move(*camera));
  }
  for (const VispCamera& camera : all) {
    if (!selection.camera_name.empty() && camera.name != selection.camera_name) continue;
    if (!image_size.empty() && camera.width > 0 &&
        (camera.width != image_size.width || camera.height != image_size.height))
      continue;
    for (const VispModel& m : camera.models)
      if (m.type == wanted) matches.push_back({&camera, &m});
  }
  std::string found;
  for (const VispCamera& camera : all) found += (found.empty() ? "" : "; ") + camera.describe();
  if (matches.empty()) {
    std::string want = "a " + wanted + " model";
    if (!selection.camera_name.empty()) want += " named \"" + selection.camera_name + "\"";
    if (!image_size.empty())
      want += " for " + std::to_string(image_size.width) + "x" + std::to_string(image_size.height) + " images";
    return Failure{xml.string() + ": no <camera> has " + want + " (found: " + found + ")"};
  }
  if (matches.size() > 1)
    return Failure{xml.string() + ": " + std::to_string(matches.size()) + " cameras match (" + found +
                   "); choose one by name"};

  const auto& [camera, model] = matches.front();
  const int width = camera->width > 0 ? camera->width : image_size.width;
  const int height = camera->height > 0 ? camera->height : image_size.height;
  if (width <= 0 || height <= 0) return Failure{xml.string() + ": the camera gives no image size and none was given"};
  CameraIntrinsics c = CameraIntrinsics::pinhole(width, height, model->px, model->py, model->u0, model->v0);
  c.distortion[0] = model->kud;
  if (const std::string why = c.validationError(); !why.empty()) return Failure{xml.string() + ": " + why};
  return c;
}

Result<Dataset> readVispSequence(const fs::path& image_dir, const fs::path& xml, const VispCameraSelection& selection) {
  auto dataset = readImageDirectory(image_dir);
  if (!dataset) return Failure{dataset.error()};
  auto size = probeImageSize(dataset->views.front().image_path);
  if (!size) return Failure{size.error()};
  // Passing the image size skips cameras calibrated for another size.
  auto intrinsics = readVispCameraXml(xml, selection, *size);
  if (!intrinsics) return Failure{intrinsics.error()};
  dataset->format = "visp";
  dataset->intrinsics = *intrinsics;
  return dataset;
}

}  // namespace diminish::hal
