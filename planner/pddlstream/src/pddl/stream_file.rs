//! PDDLStream stream declarations: `(define (stream NAME) (:stream ..) (:function ..) (:predicate ..))`.

use super::parser::{atom, define_form, error, typed_list};
use super::sexpr::{SExpr, read_all};
use super::{Atom, ParseError, Term};

/// A stream schema: given inputs satisfying `domain`, it generates output tuples that make
/// `certified` true. A stream without outputs is a test.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamSchema {
    pub name: String,
    pub inputs: Vec<String>,
    pub domain: Vec<Atom>,
    pub outputs: Vec<String>,
    pub certified: Vec<Atom>,
    /// Predicates of the state the stream reads (PDDLStream's `:fluents`): each call is
    /// given the facts of these predicates that hold where the plan uses its result, and
    /// its certified facts hold only there (a motion planned among the objects where they
    /// stand then).
    pub fluents: Vec<String>,
    pub line: usize,
}

impl StreamSchema {
    pub fn is_test(&self) -> bool {
        self.outputs.is_empty()
    }
}

/// A `:function` declaration: a numeric function (used as an action cost) defined for
/// arguments satisfying `domain`.
#[derive(Debug, Clone, PartialEq)]
pub struct FunctionSchema {
    pub name: String,
    pub params: Vec<String>,
    pub domain: Vec<Atom>,
    pub line: usize,
}

/// All declarations of a stream file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StreamFile {
    pub name: String,
    pub streams: Vec<StreamSchema>,
    pub functions: Vec<FunctionSchema>,
    pub file: String,
}

fn conjunction(e: &SExpr, file: &str) -> Result<Vec<Atom>, ParseError> {
    match e.head() {
        Some("and") => e.list().unwrap()[1..]
            .iter()
            .map(|x| atom(x, file))
            .collect(),
        None if e.list().is_some_and(|l| l.is_empty()) => Ok(Vec::new()),
        _ => Ok(vec![atom(e, file)?]),
    }
}

fn vars(e: &SExpr, file: &str) -> Result<Vec<String>, ParseError> {
    let l = e.list().ok_or_else(|| error(file, e, "expected (?vars)"))?;
    let names: Vec<String> = typed_list(l, file)?.into_iter().map(|t| t.name).collect();
    if let Some(n) = names.iter().find(|n| !n.starts_with('?')) {
        return Err(error(file, e, &format!("`{n}` must be a variable")));
    }
    Ok(names)
}

fn predicates(e: &SExpr, file: &str) -> Result<Vec<String>, ParseError> {
    let l = e
        .list()
        .ok_or_else(|| error(file, e, "expected (Predicate ..)"))?;
    l.iter()
        .map(|x| {
            x.atom()
                .filter(|n| !n.starts_with('?'))
                .map(str::to_string)
                .ok_or_else(|| error(file, x, "expected a predicate name"))
        })
        .collect()
}

fn stream(items: &[SExpr], whole: &SExpr, file: &str) -> Result<StreamSchema, ParseError> {
    let name = items
        .get(1)
        .and_then(|x| x.atom())
        .ok_or_else(|| error(file, whole, "stream needs a name"))?;
    let mut s = StreamSchema {
        name: name.to_string(),
        inputs: Vec::new(),
        domain: Vec::new(),
        outputs: Vec::new(),
        certified: Vec::new(),
        fluents: Vec::new(),
        line: whole.line,
    };
    let mut i = 2;
    while i < items.len() {
        let key = items[i]
            .atom()
            .ok_or_else(|| error(file, &items[i], "expected a :keyword"))?;
        let val = items
            .get(i + 1)
            .ok_or_else(|| error(file, whole, &format!("{key} has no value")))?;
        match key {
            ":inputs" => s.inputs = vars(val, file)?,
            ":domain" => s.domain = conjunction(val, file)?,
            ":outputs" => s.outputs = vars(val, file)?,
            ":certified" => s.certified = conjunction(val, file)?,
            ":fluents" => s.fluents = predicates(val, file)?,
            _ => return Err(error(file, &items[i], "unknown stream section")),
        }
        i += 2;
    }
    let known: Vec<&String> = s.inputs.iter().chain(&s.outputs).collect();
    for a in s
        .domain
        .iter()
        .map(|a| (a, true))
        .chain(s.certified.iter().map(|a| (a, false)))
    {
        for t in &a.0.args {
            if let Term::Var(v) = t {
                let ok = if a.1 {
                    s.inputs.contains(v)
                } else {
                    known.contains(&v)
                };
                if !ok {
                    return Err(error(
                        file,
                        whole,
                        &format!(
                            "variable {v} of {} is not an input{}",
                            a.0,
                            if a.1 { "" } else { " or output" }
                        ),
                    ));
                }
            }
        }
    }
    if s.certified.is_empty() {
        return Err(error(file, whole, "stream certifies nothing"));
    }
    Ok(s)
}

/// `(:function (Name ?a ?b) domain)` or `(:predicate (Name ?a) domain)` (a test).
fn head_and_domain(
    items: &[SExpr],
    whole: &SExpr,
    file: &str,
) -> Result<(Atom, Vec<String>, Vec<Atom>), ParseError> {
    let head = items
        .get(1)
        .ok_or_else(|| error(file, whole, "needs a head (Name ?args)"))?;
    let head = atom(head, file)?;
    let mut params = Vec::new();
    for t in &head.args {
        match t {
            Term::Var(v) => params.push(v.clone()),
            Term::Const(c) => return Err(error(file, whole, &format!("`{c}` must be a variable"))),
        }
    }
    let domain = match items.get(2) {
        Some(d) => conjunction(d, file)?,
        None => Vec::new(),
    };
    Ok((head, params, domain))
}

/// Parses a PDDLStream stream file. `:predicate` declarations become test streams that
/// certify their head.
pub fn parse_stream_file(text: &str, file: &str) -> Result<StreamFile, ParseError> {
    let forms = read_all(text, file)?;
    let (name, sections) = define_form(&forms, "stream", file)?;
    let mut out = StreamFile {
        name,
        file: file.to_string(),
        ..StreamFile::default()
    };
    for s in sections {
        let items = s
            .list()
            .ok_or_else(|| error(file, s, "expected a (:stream ...)"))?;
        match s.head() {
            Some(":stream") => out.streams.push(stream(items, s, file)?),
            Some(":function") => {
                let (head, params, domain) = head_and_domain(items, s, file)?;
                out.functions.push(FunctionSchema {
                    name: head.predicate,
                    params,
                    domain,
                    line: s.line,
                });
            }
            Some(":predicate") => {
                let (head, params, domain) = head_and_domain(items, s, file)?;
                out.streams.push(StreamSchema {
                    name: head.predicate.clone(),
                    inputs: params,
                    domain,
                    outputs: Vec::new(),
                    certified: vec![head],
                    fluents: Vec::new(),
                    line: s.line,
                });
            }
            _ => return Err(error(file, s, "unknown stream-file section")),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_streams_functions_and_tests() {
        let f = parse_stream_file(
            "(define (stream s)
               (:stream sample-pose :inputs (?b ?r) :domain (and (Block ?b) (Region ?r))
                :outputs (?p) :certified (and (Pose ?b ?p) (Contained ?b ?p ?r)))
               (:stream cfree :inputs (?p1 ?p2) :domain (and (Pose ?a ?p1)) :certified (CFree ?p1 ?p2))
               (:function (Dist ?q1 ?q2) (and (Conf ?q1) (Conf ?q2))))",
            "s.pddl",
        );
        assert!(f.is_err(), "?a is not an input of cfree");
        let f = parse_stream_file(
            "(define (stream s)
               (:stream sample-pose :inputs (?b ?r) :domain (and (Block ?b) (Region ?r))
                :outputs (?p) :certified (and (Pose ?b ?p) (Contained ?b ?p ?r)))
               (:stream cfree :inputs (?p1 ?p2) :domain (and (Pose ?p1)) :certified (CFree ?p1 ?p2))
               (:function (Dist ?q1 ?q2) (and (Conf ?q1) (Conf ?q2))))",
            "s.pddl",
        )
        .unwrap();
        assert_eq!(f.streams.len(), 2);
        assert!(f.streams[1].is_test());
        assert_eq!(f.streams[0].outputs, vec!["?p"]);
        assert_eq!(f.functions[0].name, "dist");
        assert_eq!(f.functions[0].domain.len(), 2);
    }

    #[test]
    fn parses_fluents() {
        let f = parse_stream_file(
            "(define (stream s)
               (:stream motion :inputs (?q1 ?q2) :domain (and (Conf ?q1) (Conf ?q2))
                :fluents (AtPose AtGrasp) :outputs (?t) :certified (Motion ?q1 ?t ?q2)))",
            "s.pddl",
        )
        .unwrap();
        assert_eq!(f.streams[0].fluents, vec!["atpose", "atgrasp"]);
        let e = parse_stream_file(
            "(define (stream s)
               (:stream motion :inputs (?q1) :domain (Conf ?q1)
                :fluents (?x) :outputs (?t) :certified (Motion ?q1 ?t)))",
            "s.pddl",
        )
        .unwrap_err();
        assert!(e.message.contains("predicate name"), "{e}");
    }
}

#[cfg(test)]
mod error_tests {
    use super::*;

    #[test]
    fn errors_name_file_line_and_form() {
        let e = parse_stream_file(
            "(define (stream s)\n\n  (:stream g :inputs (?a) :domain (P ?a) :outputs (?b)))",
            "s.pddl",
        )
        .unwrap_err();
        assert_eq!((e.file.as_str(), e.line), ("s.pddl", 3));
        assert!(e.message.contains("certifies nothing"), "{e}");
        let e = parse_stream_file(
            "(define (stream s)\n (:stream g :inputs (a) :domain (P a) :certified (Q a)))",
            "s.pddl",
        )
        .unwrap_err();
        assert!(e.to_string().contains("must be a variable"), "{e}");
    }
}
